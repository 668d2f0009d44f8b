"""LIMEN: discover reinforcement-learning interfaces (observation and reward programs)."""

__version__ = "0.1.0"
