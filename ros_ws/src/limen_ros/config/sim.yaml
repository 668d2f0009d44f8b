# The sim nodes' settings. Keyed /** so it holds for every sim whatever name a launch
# file gives it (evolve.launch.py starts limen_sim_0 ... limen_sim_<N-1>).
# `name` (the claimant's name on the domain) is left to its default, unique per process.
/**:
  ros__parameters:
    task: ""                # claim only this task's candidates; "" any
    workers: 1              # sandboxed workers (claimants) in this node, on the CPU
    devices: ""             # e.g. "0,1": workers_per_device workers on each GPU instead
    workers_per_device: 1
    heartbeat_s: 1.0
    claim_timeout_s: 5.0
    out: ""                 # where rollout bags go; "" the run directory the job names
    publish: true           # publish a rollout per step on /limen/<task>/...
    rate: 0.0               # rollout steps per second when publishing; 0 as fast as possible
