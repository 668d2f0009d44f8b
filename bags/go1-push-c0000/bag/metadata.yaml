rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    limen.candidate: c0000
    limen.dt: '0.02'
    limen.fitness: ''
    limen.interface: code/c0000.py
    limen.raw_fields: 
      qpos,qvel,ctrl,actuator_force,cum_pos_error,gravity,gyro,heading,height,last_act,local_linvel,pos_xy,push_count,push_force,step_count,upvector
    limen.steps: '98'
    limen.success: 'false'
    limen.task: go1-push
  duration:
    nanoseconds: 1960000000
  files:
  - duration:
      nanoseconds: 1960000000
    message_count: 1779
    path: c0000-0.mcap
    starting_time:
      nanoseconds_since_epoch: 1797164579222900037
  message_count: 1779
  relative_file_paths:
  - c0000-0.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797164579222900037
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/ctrl
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/actuator_force
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/cum_pos_error
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/gravity
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/gyro
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/heading
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/height
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/last_act
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/local_linvel
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/pos_xy
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/push_count
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/push_force
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/step_count
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Int32MultiArray
      type_description_hash: 
        RIHS01_84a7346323525d1b4dfca899df3820f245e54009dac5a6b69217d14fdefd1701
  - message_count: 99
    topic_metadata:
      name: /limen/go1_push/raw/upvector
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 98
    topic_metadata:
      name: /limen/go1_push/obs
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float32MultiArray
      type_description_hash: 
        RIHS01_0599f6f85b4bfca379873a0b4375a0aca022156bd2d7021275d116ed1fa8bfe0
  - message_count: 98
    topic_metadata:
      name: /limen/go1_push/action
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float32MultiArray
      type_description_hash: 
        RIHS01_0599f6f85b4bfca379873a0b4375a0aca022156bd2d7021275d116ed1fa8bfe0
  - message_count: 98
    topic_metadata:
      name: /limen/go1_push/reward
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/Float32
      type_description_hash: 
        RIHS01_7170d3d8f841f7be3172ce5f4f59f3a4d7f63b0447e8b33327601ad64d83d6e2
  version: 9
