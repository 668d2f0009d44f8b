"""Easy: pick up the blue pyramid. One 9x9 room, a red ball as distractor, 80 steps."""

from xminigrid.core.goals import AgentHoldGoal

from limen.authoring.gridworld import tile, xland_task
from limen.core.task import Budget

TASK = xland_task(
    name="gridworld-easy",
    description="Pick up the blue pyramid in a 9x9 room within 80 steps. A red ball is a distractor.",
    env_id="XLand-MiniGrid-R1-9x9",
    goal=AgentHoldGoal(tile=tile("PYRAMID", "BLUE")),
    rules=[],
    init_tiles=[tile("PYRAMID", "BLUE"), tile("BALL", "RED")],
    max_steps=80,
    # Reference budgets (configs/easy_pickup.yaml): cascade 0.5 M, full 1 M, threshold 0.05.
    budget=Budget(cascade_steps=500_000, full_steps=1_000_000, cascade_threshold=0.05),
    offline={"pick": ("PYRAMID", "BLUE"), "carry": ("PYRAMID", "BLUE"), "target": None,
             "goal": "hold", "others": [("BALL", "RED")]},
)
