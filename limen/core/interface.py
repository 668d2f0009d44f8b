"""An interface: the observation program φ and the reward program R, as source text.

Plain data; what may be done with it (parse, check, trace behind the wall, export) is
``limen.safety``'s."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Interface:
    observation: str  # source defining get_observation(state)
    reward: str  # source defining compute_reward(state, action, next_state)

    @classmethod
    def from_text(cls, text: str) -> "Interface":
        """One file holding both functions (the exported form)."""
        return cls(observation=text, reward=text)
