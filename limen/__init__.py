"""LIMEN: discover reinforcement-learning interfaces (observation and reward programs).

Data flows one way, and so do the imports: a task's programs are checked, trained and
scored, the score goes into the archive, and the archive feeds the mutator.

    task.py        what a task is (Task, Budget, EnvStep) and how task files are found
    safety/        untrusted code: parsing and checking programs, the sandboxed worker
    training/      the inner loop: PPO trainers, one candidate's evaluation, hacking check
    evolution/     the outer loop: Evolution's ask/tell, archive, run directory, drivers
    mutators/      proposals: the offline gene libraries, LLM clients, prompts, replay
    genomes/       offline genomes as data: the library trainer compiled once per task, and
                   the worker's batch of genomes (``limen evolve --batch G``)
    robot/         robot-side I/O: policies and rollouts, φ on raw state, ROS messages, bags
    report/        what people read: the progress display, figures, the HTML report
    authoring/     for task writers: the MuJoCo and gridworld task builders, check-task
    cli.py         ``limen``: a thin shell over the calls above
    stop.py        a run's graceful stop on SIGTERM or Ctrl-C

Each subpackage's docstring lists its modules. The ROS 2 nodes (``ros_ws/src/limen_ros``)
are thin shells over ``evolution`` and ``robot``; tasks live apart, one file each, under
``tasks/``.
"""

__version__ = "0.1.0"
