# The evolve node's settings (ros2 run limen_ros evolve --ros-args --params-file evolve.yaml
# -p out:=runs/NAME). evolve.launch.py passes this file, then its arguments on top.
# `out` (the run directory) has no default here: every run names its own.
limen_evolve:
  ros__parameters:
    task: gridworld-easy
    iterations: 10
    mutator: offline        # offline, anthropic, openai (the key comes from the environment)
    seed: 0
    resume: false
    # The trainer: ours (LIMEN's PPO), paper (the reference's, as limen evolve --ppo paper)
    # or another preset of the task, or a JSON object of PPOConfig overrides on ours.
    ppo: ours
    parallel: 2             # candidates out at once
    timeout_s: 10.0         # heartbeat silence before a candidate goes to another sim
    reoffer_s: 2.0
    seconds: 900.0          # wall-clock limit per candidate
    memory_mb: 8192         # resident-memory limit per candidate
    rollout: true           # when done, one sim rolls the best policy out and writes a bag
    save_policies: false
    fitness: final          # final (the paper's) or robust (the lower of it and a 2x training)
    # Budget: -1 keeps the task's own (or the ppo preset's).
    cascade_steps: -1
    full_steps: -1
    seeds: -1
    num_envs: -1
    num_steps: -1
    eval_episodes: -1
    chunks: -1
    cascade_threshold: -1.0
    # LLM mutation, as limen evolve's flags.
    evolve: joint           # joint, reward or obs
    iid: 0
    max_cost: -1.0          # USD; -1: no limit
    model: ""
    base_url: ""
