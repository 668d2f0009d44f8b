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
