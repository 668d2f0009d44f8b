# The phi node on a Franka Emika Panda (robot mode): φ reads the robot's own messages only.
# ros2 run limen_ros phi --ros-args --params-file panda.yaml -p interface:=... -p policy:=...
# Point each topic at what your setup publishes. Message layout (tasks/panda_track.py,
# SENSOR_MESSAGES):
#   joint_states     sensor_msgs/JointState        position, velocity: the 7 arm joints
#   gripper_states   sensor_msgs/JointState        position: the 2 fingers (m)
#   joint_commands   sensor_msgs/JointState        position: the 8 joint targets commanded
#   target           geometry_msgs/PointStamped    the target to track (m); its header stamp
#                                                  is the trajectory clock (from the first)
#   target_velocity  geometry_msgs/Vector3Stamped  its velocity (m/s)
#   gripper          geometry_msgs/PointStamped    the gripper, by the driver's kinematics (m)
limen_phi:
  ros__parameters:
    task: panda-track
    observe: robot
    sync: arrival
    joint_states_topic: /franka/joint_states
    gripper_states_topic: /franka_gripper/joint_states
    joint_commands_topic: /limen/panda/joint_commands
    target_topic: /limen/panda/target
    target_velocity_topic: /limen/panda/target_velocity
    gripper_topic: /limen/panda/ee_position
