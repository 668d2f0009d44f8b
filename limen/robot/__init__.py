"""The robot side, above the evolution: an exported φ applied to raw state, live (the
``phi`` node) or offline (``limen score``).

    phi.py   φ as a robot-side function over the driver's messages or a bag
"""
