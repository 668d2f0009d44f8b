"""Robot-side I/O: a trained policy and its φ outside the training graph.

    policy.py       trained policies on disk, run with NumPy alone
    rollout.py      run a policy with its φ, recording every step as a robot would
    phi.py          an exported φ applied to raw state, live (``phi`` node) or offline
                    (``limen score``)
    bags.py         trajectories as ROS 2 messages and rosbag2 MCAP bags (encoder.py:
                    one step's messages, the topic layout)
    mode.py         observe modes: robot mode, where φ reads only the robot's sensors
    sensor_msgs.py  sensors as the standard messages a robot's drivers publish
    robot_bags.py   a robot-mode episode as those messages, the privileged state apart
    transfer.py     ``limen eval --transfer``: a trained policy in native MuJoCo
    cdr.py, cdr_decode.py, raw_frame.py, stamps.py
                    the raw-state messages' bytes: written and read without message
                    objects, stamped by step, one frame a step where a robot can pack it
    sim_jobs.py     what a ``sim`` node does with a granted job: evaluate, or roll out
"""
