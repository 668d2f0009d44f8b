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
                            # (control external: the control rate; 0 lockstep)
    control: jobs           # external: step one episode on published actions, claim nothing
    seed: 0                 # external: the episode's seed
    steps: 0                # external: at most this many steps; 0 the task's limit
    action_topic: ""        # external: "" /limen/<task>/phi_action
    resend_s: 0.5           # external: re-send a state not yet answered
    interface: ""           # external: R for the episode's bag (with out)
    raw_frame: false        # external: each state also as one /limen/<task>/raw_frame message
