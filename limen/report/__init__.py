"""What people read: nothing here changes a run.

    display.py      the live progress display of ``limen evolve``, the tables of ``limen show``
    figures.py      matplotlib figures (Agg) as base64 PNG strings
    page.py         ``limen report``: one self-contained HTML page for runs or an ablation
"""
