rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    limen.candidate: c0000
    limen.dt: '0.05'
    limen.fitness: ''
    limen.interface: code/c0000.py
    limen.raw_fields: grid,position,direction,pocket,step_num
    limen.steps: '8'
    limen.success: 'true'
    limen.task: gridworld-easy
  duration:
    nanoseconds: 400000000
  files:
  - duration:
      nanoseconds: 400000000
    message_count: 69
    path: c0000-0.mcap
    starting_time:
      nanoseconds_since_epoch: 1797164711833365624
  message_count: 69
  relative_file_paths:
  - c0000-0.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797164711833365624
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 9
    topic_metadata:
      name: /limen/gridworld_easy/raw/grid
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Int32MultiArray
      type_description_hash: 
        RIHS01_84a7346323525d1b4dfca899df3820f245e54009dac5a6b69217d14fdefd1701
  - message_count: 9
    topic_metadata:
      name: /limen/gridworld_easy/raw/position
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Int32MultiArray
      type_description_hash: 
        RIHS01_84a7346323525d1b4dfca899df3820f245e54009dac5a6b69217d14fdefd1701
  - message_count: 9
    topic_metadata:
      name: /limen/gridworld_easy/raw/direction
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Int32MultiArray
      type_description_hash: 
        RIHS01_84a7346323525d1b4dfca899df3820f245e54009dac5a6b69217d14fdefd1701
  - message_count: 9
    topic_metadata:
      name: /limen/gridworld_easy/raw/pocket
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Int32MultiArray
      type_description_hash: 
        RIHS01_84a7346323525d1b4dfca899df3820f245e54009dac5a6b69217d14fdefd1701
  - message_count: 9
    topic_metadata:
      name: /limen/gridworld_easy/raw/step_num
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Int32MultiArray
      type_description_hash: 
        RIHS01_84a7346323525d1b4dfca899df3820f245e54009dac5a6b69217d14fdefd1701
  - message_count: 8
    topic_metadata:
      name: /limen/gridworld_easy/obs
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float32MultiArray
      type_description_hash: 
        RIHS01_0599f6f85b4bfca379873a0b4375a0aca022156bd2d7021275d116ed1fa8bfe0
  - message_count: 8
    topic_metadata:
      name: /limen/gridworld_easy/action
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float32MultiArray
      type_description_hash: 
        RIHS01_0599f6f85b4bfca379873a0b4375a0aca022156bd2d7021275d116ed1fa8bfe0
  - message_count: 8
    topic_metadata:
      name: /limen/gridworld_easy/reward
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float32
      type_description_hash: 
        RIHS01_7170d3d8f841f7be3172ce5f4f59f3a4d7f63b0447e8b33327601ad64d83d6e2
  version: 9
