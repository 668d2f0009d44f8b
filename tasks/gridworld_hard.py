"""Hard: the blue pyramid turns into a green ball when picked up; put the ball next to
the yellow hex. Four rooms, 13x13, 400 steps, with the reference's distractors (a purple
ball and an orange square, whose rule makes a useless grey star)."""

from xminigrid.core.goals import TileNearGoal
from xminigrid.core.rules import AgentHoldRule, TileNearRule

from limen.authoring.gridworld import tile, xland_task
from limen.core.task import Budget

TASK = xland_task(
    name="gridworld-hard",
    description=("Four rooms, 13x13, 400 steps. Pick up the blue pyramid: in your hands it becomes a "
                 "green ball. Put the green ball down next to the yellow hex. A purple ball and an "
                 "orange square are distractors (putting them together makes a useless grey star)."),
    env_id="XLand-MiniGrid-R4-13x13",
    goal=TileNearGoal(tile_a=tile("BALL", "GREEN"), tile_b=tile("HEX", "YELLOW")),
    rules=[
        AgentHoldRule(tile=tile("PYRAMID", "BLUE"), prod_tile=tile("BALL", "GREEN")),
        TileNearRule(tile_a=tile("BALL", "PURPLE"), tile_b=tile("SQUARE", "ORANGE"),
                     prod_tile=tile("STAR", "GREY")),
    ],
    init_tiles=[tile("PYRAMID", "BLUE"), tile("HEX", "YELLOW"), tile("BALL", "PURPLE"),
                tile("SQUARE", "ORANGE")],
    max_steps=400,
    # Reference budgets (configs/hard_rule_chain.yaml): cascade 3 M, full 5 M, threshold 0.01.
    budget=Budget(cascade_steps=3_000_000, full_steps=5_000_000, cascade_threshold=0.01),
    offline={"pick": ("PYRAMID", "BLUE"), "carry": ("BALL", "GREEN"),
             "target": ("HEX", "YELLOW"), "goal": "near",
             "others": [("BALL", "PURPLE"), ("SQUARE", "ORANGE")]},
)
