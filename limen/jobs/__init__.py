"""Jobs: one unit of work a sandboxed worker runs, the same whoever asks (an evolution,
``limen eval``, a ROS ``sim`` node). Above training, below the mutators.

    evaluate.py   one candidate evaluated (``evaluate_job``), and run in a worker (``run_job``)
    rollout.py    run a policy with its φ, recording every step as a robot would
    transfer.py   ``limen eval --transfer``: a trained policy in native MuJoCo
    sim.py        what a ``sim`` node does with a granted job: evaluate, or roll out
"""
