"""ROS messages and bags without ROS: trajectories as the standard messages a robot's
drivers publish, written and read as rosbag2 MCAP bags. Above the ground floor only.

    bags.py         trajectories as ROS 2 messages and rosbag2 MCAP bags (encoder.py:
                    one step's messages, the topic layout)
    sensor_msgs.py  sensors as the standard messages a robot's drivers publish
    robot_bags.py   a robot-mode episode as those messages, the privileged state apart
    cdr.py, cdr_decode.py, raw_frame.py, stamps.py
                    the raw-state messages' bytes: written and read without message
                    objects, stamped by step, one frame a step where a robot can pack it
"""
