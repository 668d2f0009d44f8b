"""gridworld-chain with the ``stages`` hint removed: the same task, goal, rules and budget,
so an offline run on it shows what the gene library offers a chain it is not told about."""

import dataclasses

from limen_tasks.gridworld_chain import TASK as _CHAIN

TASK = dataclasses.replace(
    _CHAIN, name="gridworld-chain-nostages",
    offline={k: v for k, v in _CHAIN.offline.items() if k != "stages"})
