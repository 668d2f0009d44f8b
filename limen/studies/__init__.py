"""Studies built of whole runs, above the evolution and the report.

    ablate.py   ``limen ablate``: the paper's joint / reward-only / observation-only /
                i.i.d. comparison, retrained on fresh seeds
"""
