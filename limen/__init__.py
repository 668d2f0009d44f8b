"""LIMEN: discover reinforcement-learning interfaces (observation and reward programs).

Data flows one way, and so do the imports: a task's programs are checked, trained and
scored, the score goes into the archive, and the archive feeds the mutator. The
subpackages are floors, lowest first; each imports only the floors below it, imports
inside functions included (tests/test_layout.py checks it):

    core/        plain types: Task, observe modes, sensors, Settings, records, the
                 archive, the run directory, the graceful stop
    authoring/   the builders a task file imports (MuJoCo, gridworld)
    rosio/       ROS messages and rosbag2 bags, without ROS
    safety/      untrusted code: the gate, the walled tracing process, graphs, workers
    training/    the inner loop: PPO trainers, one candidate's evaluation, policies,
                 the hacking check
    jobs/        what a sandboxed worker runs, whoever asks: evaluate a candidate
                 (EvalJob), ``limen eval``'s one interface, rollouts, transfer
    mutators/    proposals: the offline gene libraries, LLM clients, prompts, replay
    genomes/     offline genomes as data: the library trainer compiled once per task
    evolution/   the outer loop: Evolution's ask/tell and its drivers (parallel,
                 batched, distributed)
    robot/       φ on a robot: over the driver's messages, live or from a bag
    report/      what people read: the progress display, figures, the HTML report
    task_tools/  ``limen check-task`` and ``limen new-task``
    studies/     runs of runs: ``limen ablate``
    cli/         ``limen``: a thin shell over the calls above

Each subpackage's docstring lists its modules. The ROS 2 nodes (``ros_ws/src/limen_ros``)
are thin shells over ``evolution``, ``jobs`` and ``robot``; tasks live apart, one file
each, under ``tasks/``.
"""

__version__ = "0.1.0"
