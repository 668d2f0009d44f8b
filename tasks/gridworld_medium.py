"""Medium: put the yellow pyramid next to the green square. One 9x9 room, 80 steps."""

from xminigrid.core.goals import TileNearGoal

from limen.authoring.gridworld import tile, xland_task
from limen.core.task import Budget

TASK = xland_task(
    name="gridworld-medium",
    description=("Place the yellow pyramid on a cell next to the green square (9x9 room, 80 steps): "
                 "pick the pyramid up, carry it to the square, put it down beside it."),
    env_id="XLand-MiniGrid-R1-9x9",
    goal=TileNearGoal(tile_a=tile("PYRAMID", "YELLOW"), tile_b=tile("SQUARE", "GREEN")),
    rules=[],
    init_tiles=[tile("PYRAMID", "YELLOW"), tile("SQUARE", "GREEN")],
    max_steps=80,
    # Reference budgets (configs/medium_place_near.yaml): cascade 1 M, full 2 M, threshold 0.02.
    budget=Budget(cascade_steps=1_000_000, full_steps=2_000_000, cascade_threshold=0.02),
    offline={"pick": ("PYRAMID", "YELLOW"), "carry": ("PYRAMID", "YELLOW"),
             "target": ("SQUARE", "GREEN"), "goal": "near", "others": []},
)
