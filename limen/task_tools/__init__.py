"""For people who write task files: ``limen check-task``, ``limen new-task`` and
``limen export``. It sits
high (it trains, mutates and writes bags to check a task); the builders a task file
imports are in ``limen.authoring``, low.

    check.py           ``check_task``: a task file checked before any run
    check_contract.py  the task's fields and callables, each named when wrong
    check_programs.py  the default φ and R through the same checks candidates get
    check_hints.py     the offline mutator's hints: every gene compiles on the task
    check_success.py   the success path: success fires, and the terms work, where it holds
    check_report.py    the report check-task prints
    export.py          ``limen export``, ``--interface default``: the task's own interface
    new_task.py        ``limen new-task``: a task file from a template
    templates.py       the templates (gridworld, MuJoCo)
"""
