# The phi node on a Unitree Go1 (robot mode): φ reads the robot's own messages only.
# ros2 run limen_ros phi --ros-args --params-file go1.yaml -p interface:=... -p policy:=...
# Topic names are those of a typical Go1 ROS 2 driver and state estimator; point each at
# what your driver publishes. Message layout (tasks/go1_push.py, SENSOR_MESSAGES):
#   joint_states  sensor_msgs/JointState  position, velocity, effort: 12 joints, legs FR, FL,
#                                         RR, RL x hip, thigh, calf (rad, rad/s, N m)
#   imu           sensor_msgs/Imu         angular_velocity (body, rad/s); linear_acceleration
#                                         (m/s^2): φ's gravity direction is -it / 9.81
#   odom          nav_msgs/Odometry       pose x, y and yaw from the start pose; twist.linear
#                                         in the body frame (m/s)
# The last action is the node's own (the action it published last).
limen_phi:
  ros__parameters:
    task: go1-push
    observe: robot
    sync: arrival           # a driver's topics carry their own stamps: assemble by arrival
    joint_states_topic: /joint_states
    imu_topic: /imu/data
    odom_topic: /odom
