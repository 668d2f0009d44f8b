"""The ground floor: plain types every other floor reads, importing nothing of limen's
above them.

    task.py      what a task is (Task, Budget, EnvStep), how task files are found
    interface.py an interface: φ's and R's source text
    results.py   one candidate's evaluation result (EvalResult), typed, to and from JSON
    mode.py      observe modes: robot mode, where φ reads only the robot's sensors
    sensors.py   ``Sensor``: a robot's sensors and their error model (robot mode)
    settings.py  a run's Settings, and the one rule for resuming them
    record.py    a candidate's record read: elite or not, best, cost
    archive.py   the MAP-Elites archive: observation dimension x reward AST nodes
    store.py     a run directory on disk (run.json, candidates.jsonl, pending/ ...)
    stop.py      a run's graceful stop on SIGTERM or Ctrl-C
"""
