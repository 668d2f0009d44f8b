"""Token prices, from a small editable table, and what a call cost."""

from __future__ import annotations

import tomllib
from pathlib import Path

DEFAULT_PRICES = Path(__file__).with_name("prices.toml")


class Prices:
    def __init__(self, path: str | Path | None = None):
        path = Path(path or DEFAULT_PRICES)
        try:
            table = tomllib.loads(path.read_text())["models"]
        except (OSError, KeyError, tomllib.TOMLDecodeError) as e:
            raise ValueError(f"cannot read the price table {path}: {e}") from None
        self.path = path
        self.table = {k: (float(v[0]), float(v[1])) for k, v in table.items()}

    def lookup(self, model: str) -> tuple[float, float] | None:
        """USD per million (input, output) tokens, or None for an unknown model."""
        name = model.rsplit("/", 1)[-1]
        keys = [k for k in self.table if name.startswith(k)]
        return self.table[max(keys, key=len)] if keys else None

    def cost(self, model: str, input_tokens: int, output_tokens: int) -> float | None:
        price = self.lookup(model)
        if price is None:
            return None
        return (input_tokens * price[0] + output_tokens * price[1]) / 1e6
