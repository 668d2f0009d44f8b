"""Genomes as data: the offline mutator's candidates trained without a compile each.

A genome (which library features φ concatenates, which reward terms R sums with which
weights) is given to a trainer compiled once per task as arrays, so a new genome is new
input, and a batch of them trains in one graph (``limen evolve --batch G``).

    library.py   the task's gene library as one program; a genome as ``Genes``; φ and R
                 of a genome, equal to its rendered program's
    engine.py    the worker's side: G slots x seeds on one compiled trainer, one job per
                 chunk, a slot refilled when its genome is done (the cascade per genome)

The scheduler that proposes genomes and tells their results is
``limen.evolution.batched``; the trainer is the ordinary MLP trainer with
``make_trainer(..., genes=True)``.
"""
