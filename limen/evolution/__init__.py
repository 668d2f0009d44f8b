"""The outer loop: propose a candidate from the archive, train it, insert it.

    evolve.py       Settings and Evolution: ask() the next candidate and its job,
                    tell() a job's result; the sequential loop; the sandboxed job itself
    record.py       accessors for what a candidates.jsonl line holds
    archive.py      the MAP-Elites grid (observation dimension x reward AST nodes)
    store.py        the run directory: candidates.jsonl, code/, pending/, best_interface.py
    parallel.py     K sandboxed workers on one machine, a scheduler over ask/tell
    batched.py      ``--batch G``: offline genomes G at a time as data (limen/genomes/),
                    the cascade per genome, a scheduler over ask/tell
    distributed.py  the claim/grant protocol the ROS nodes share jobs with, and its driver
    ablate.py       ``limen ablate``: the paper's configurations side by side
"""
