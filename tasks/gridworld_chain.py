"""Chain: make a red star and pick it up. Put the yellow key down next to the blue ball
(a rule turns the ball into a red star), then pick the star up. One 9x9 room, 100 steps.

The goal is holding the star, which does not exist until the rule has made it: its
stages (``stages`` in the hints) tell the offline mutator's gene library the order.
"""

from xminigrid.core.goals import AgentHoldGoal
from xminigrid.core.rules import TileNearRule

from limen.authoring.gridworld import tile, xland_task
from limen.core.task import Budget

KEY, BALL, STAR = ("KEY", "YELLOW"), ("BALL", "BLUE"), ("STAR", "RED")

TASK = xland_task(
    name="gridworld-chain",
    description=("Pick up the yellow key and put it down next to the blue ball: together they "
                 "make a red star (where the ball was). Then pick up the red star. One 9x9 "
                 "room, 100 steps."),
    env_id="XLand-MiniGrid-R1-9x9",
    goal=AgentHoldGoal(tile=tile(*STAR)),
    rules=[TileNearRule(tile_a=tile(*KEY), tile_b=tile(*BALL), prod_tile=tile(*STAR))],
    init_tiles=[tile(*KEY), tile(*BALL)],
    max_steps=100,
    # Between medium's budget and hard's: three stages in one small room.
    budget=Budget(cascade_steps=1_000_000, full_steps=2_000_000, cascade_threshold=0.01),
    offline={
        # The final goal, as the library's single-stage genes read it: hold the star.
        "pick": STAR, "carry": STAR, "target": None, "goal": "hold",
        # The chain's ingredients, so hints without stages still locate them.
        "others": [KEY, BALL],
        "stages": [
            {"obtain": KEY},
            {"obtain": STAR, "bring": KEY, "near": BALL},
            {"obtain": STAR},
        ],
        "gamma": 0.99,  # the PPO discount (PPOConfig's default: the task sets no ppo)
    },
)
