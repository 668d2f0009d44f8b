"""The inner loop: a fixed PPO trainer family, and one candidate's evaluation on it.

The fitness is the task's own binary success metric, measured on evaluation episodes,
never the evolved reward.

    evaluate.py       score one interface: check it, train it through the cascade,
                      fitness and curves (what ``limen eval`` and the sandboxed worker run)
    config.py         PPOConfig (every setting, grouped by trainer), config_for (a task's
                      settings and overrides), preset_overrides (``--ppo NAME``)
    plan.py           a budget as chunks of updates; prefix_checkpoint (1x inside 2x)
    checkpoint.py     a training's learner saved after every chunk, taken up after a stop
    trainer.py        make_trainer (the trainer cfg.network names), compile_trainer
    mlp_trainer.py    PPO on MLPs, discrete or continuous actions (the default)
    gru_trainer.py    PPO on the reference's recurrent net, whole sequences per minibatch
  the networks:
    mlp.py            MLP actor-critic, Gaussian head, observation normalisation
    gru.py            the reference's GRU actor-critic
    distributions.py  categorical and diagonal-Gaussian actions: samples, log-probabilities
  what both trainers share:
    rollout.py        the batched environments with φ and R, the Runner, episode totals
    ppo.py            GAE, the clipped loss, the optimiser, the epochs of minibatches
    eval_episodes.py  the evaluation after every chunk
    assemble.py       one seed's init/update/evaluate as a jitted Trainer over seeds
  beside them:
    hacking.py        the reward-hacking check on finished learning curves
    cpu_linalg.py     a CPU Cholesky and triangular solve that cannot wedge XLA's pool
"""
