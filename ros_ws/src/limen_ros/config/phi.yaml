# The phi node's settings: robot-side φ (and the exported policy). Set interface (and
# policy) per deployment: deploy.launch.py takes them as launch arguments.
limen_phi:
  ros__parameters:
    task: gridworld-easy
    interface: ""           # a run's best_interface.py or a bundle's policy/interface.py
    policy: ""              # a run's policies/<id>/ (or a bundle's policy/): publish phi_action
    obs_topic: ""           # "" /limen/<task>/obs
    max_skew_s: 0.5         # a frame's fields must arrive within this
    warn_period_s: 2.0      # at most one dropped-input warning per period
    sync: stamp             # frames by step stamp (unstamped input by arrival); arrival: ignore stamps
    input: fields           # one topic per raw field; frame: /limen/<task>/raw_frame, one message a step
    sample: auto            # draw discrete actions (auto: for discrete tasks), as limen.jobs.rollout does
    seed: 0                 # ... from this seed
    executor: events        # rclpy's EventsExecutor; anything else the default executor
    rt_priority: 0          # > 0: the callbacks on SCHED_FIFO at this priority
