"""The task-authoring API a task file imports: the builders, one floor above the plain
types (``limen.core``). The checks of a task file are in ``limen.task_tools``.

    mujoco.py              ``mujoco_task``: a MuJoCo task from a model, its control step and
                           a few ``Hooks`` (plus ``lazy_task``, ``brax_training``)
    (``Sensor``, a robot's sensors and their error model, is ``limen.core.sensors``;
    ``mujoco`` hands it on as ``mj.Sensor``)
    mujoco_hooks.py        ``Hooks``: a task's own part of a step, written once for both
                           simulators (``xp`` = numpy or jax.numpy)
    mujoco_mjx.py          the MJX reset and step built from the hooks
    mujoco_native.py       the native twin: the same hooks in plain float64 ``mujoco``
    mujoco_score.py        a recorded trajectory scored as training scores an episode
    mujoco_state.py        ``State``/``Data`` that φ and R see, the raw record both ways
    mujoco_assets.py       models from installed packages (Playground, the menagerie)
    gridworld.py           ``xland_task``: an XLand-MiniGrid task from a goal, rules, tiles
    gridworld_programs.py  the gridworld state doc and default φ/R texts
    gridworld_raw.py       the gridworld raw record, state_from_raw and success_from_raw
"""
