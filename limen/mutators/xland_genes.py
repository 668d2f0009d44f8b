"""Observation features and reward terms for XLand-MiniGrid tasks, as source text.

A genome names features and weighted reward terms; :func:`render` turns it into one
program defining both ``get_observation`` and ``compute_reward``. The task's
``offline`` hints say which objects matter: ``pick`` (to pick up), ``carry`` (what
the pocket then holds), ``target`` (to put it next to; None when holding is the
goal) and ``others`` (distractors), each a (tile, colour) pair of names, and how
those names read as the grid's ids: ``tile_ids`` and ``color_ids`` (name -> id; the
gridworld tasks' shared ``xland_task`` adds both).

A goal reached in stages may list them, in order, as ``stages`` (two or more; one stage
or none changes nothing). Each stage is a dict of (tile, colour) pairs:

    {"obtain": X}                        # pick X up and hold it
    {"obtain": X, "pick": Y}             # pick Y up: in the hands it becomes X (AgentHoldRule)
    {"obtain": X, "bring": A, "near": B} # put A down next to B: a rule makes X (TileNearRule)
    {"bring": A, "near": B}              # put A down next to B (a TileNearGoal)

and ``gamma`` (optional, 0.99: the trainer's default) discounts their potential terms.
Stages add per-stage features (``stage<k>_rel``, ``stage<k>_ego``, ``stage<k>_dist``),
the stage indicator ``stage`` and the current stage's aim ``stage_aim``, and
potential-difference terms ``stage<k>_progress`` and ``stage_advance``.
"""

from __future__ import annotations

import json

# name -> (dimension formula, code). ``{k}`` is a view size, ``{role}`` an object.
VIEW_SIZES = (3, 5, 7)


def _ids(hints: dict, key: str) -> dict:
    table = hints.get(key)
    if not isinstance(table, dict) or not table:
        raise ValueError(f"the task's offline hints need a non-empty {key!r} dict, name -> id "
                         "(see limen/mutators/xland_genes.py)")
    return table


def _obj(hints, pair):
    """A (tile, colour) pair of names as the grid's ids; None stays None."""
    return None if pair is None else (_ids(hints, "tile_ids")[pair[0]],
                                      _ids(hints, "color_ids")[pair[1]])


def roles(hints) -> list[str]:
    out = ["pick"]
    if hints.get("target"):
        out.append("target")
    out += [f"other{i}" for i in range(len(hints.get("others", [])))]
    return out


def feature_names(hints) -> list[str]:
    names = ["pos", "dir", "pocket", "front", "step", "phase", "aim_ego", "aim_dist",
             "aim_flags", "path_ego", "path_dist"]
    names += [f"view{k}" for k in VIEW_SIZES] + [f"seen{k}" for k in VIEW_SIZES]
    for role in roles(hints):
        names += [f"obj_{role}", f"rel_{role}", f"ego_{role}", f"dist_{role}"]
    if hints.get("target"):
        names.append("pair")
    return names + stage_feature_names(hints)


def reward_terms(hints) -> dict[str, float]:
    """Term -> weight a newly added term starts with."""
    terms = {"sparse": 1.0, "success": 1.0, "approach": 0.1, "path": 0.1, "adjacent": 0.1,
             "facing": 0.1, "step": 0.005}
    if hints.get("target"):
        terms.update(pickup=0.5, drop=0.5)
    return {**terms, **stage_reward_terms(hints)}


def default_genome(hints: dict | None = None) -> dict:
    """The task's default interface, as a genome: the 7x7 view and the sparse reward."""
    return {"obs": ["view7"], "reward": {"sparse": 1.0}}


def _feature_code(name: str) -> str:
    if is_stage_gene(name):
        return _stage_feature_code(name)
    if name.startswith("view"):
        return f"_view(state, {int(name[4:])})"
    if name.startswith("seen"):
        return f"_seen(state, {int(name[4:])})"
    fixed = {
        "pos": "_agent(state) / (SIZE - 1)",
        "dir": "jax.nn.one_hot(state.agent.direction, 4)",
        "pocket": "jnp.stack([state.agent.pocket[0] / 12.0, state.agent.pocket[1] / 11.0, "
                  "_holding(state)])",
        "front": "_front_features(state)",
        "step": "state.step_num / MAX_STEPS",
        "phase": "jnp.stack([_holding(state), 1.0 - _holding(state)])",
        "aim_ego": "_ego(state, _aim(state)) / SIZE",
        "aim_dist": "_dist(state) / (2 * SIZE)",
        "aim_flags": "_flags(state, _aim(state))",
        "path_ego": "_path(state)[1]",
        "path_dist": "_path(state)[0][None] / (4 * SIZE)",
        "pair": "(_locate(state.grid, TARGET)[0] - _locate(state.grid, PICK)[0]) / SIZE",
    }
    if name in fixed:
        return fixed[name]
    kind, role = name.split("_", 1)
    obj = {"pick": "PICK", "target": "TARGET"}.get(role, f"OTHERS[{role[5:] or 0}]")
    loc = f"_locate(state.grid, {obj})"
    return {
        "obj": f"jnp.append({loc}[0] / (SIZE - 1), {loc}[1])",
        "rel": f"({loc}[0] - _agent(state)) / SIZE",
        "ego": f"_ego(state, {loc}[0]) / SIZE",
        "dist": f"jnp.sum(jnp.abs({loc}[0] - _agent(state)))[None] / (2 * SIZE)",
    }[kind]


def _term_code(name: str, w: str) -> str:
    """Term ``name`` with its weight ``w`` as source: a number (``repr(0.5)``), or ``W[3]``
    in the library program, where the weights are data (limen/genomes/)."""
    if is_stage_gene(name):
        return _stage_term_code(name, w)
    return {
        "sparse": f"{w} * jnp.where(met, 1.0 - 0.9 * next_state.step_num / MAX_STEPS, 0.0)",
        "success": f"{w} * met",
        "approach": f"{w} * same * (d0 - d1)",
        "path": f"{w} * same * (p0 - p1)",
        # Milestones are potential differences (+w on reaching, -w on leaving), so a
        # policy cannot farm them by stepping in and out.
        "adjacent": f"{w} * same * ((d1 <= 1).astype(jnp.float32) - (d0 <= 1))",
        "facing": f"{w} * same * (_facing(next_state).astype(jnp.float32) - _facing(state))",
        "pickup": f"{w} * (_holding(next_state) - _holding(state))",
        "drop": f"-{w} * (_holding(next_state) < _holding(state)) * ~met",
        "step": f"-{w}",
    }[name]


_PREAMBLE = '''\
import jax
import jax.numpy as jnp

PICK = {pick}  # the object to pick up (tile, colour)
CARRY = {carry}  # what the pocket holds once it is picked up
TARGET = {target}  # put CARRY down next to this{no_target}
OTHERS = {others}  # distractors
DIRS = jnp.array([[-1, 0], [0, 1], [1, 0], [0, -1]])
SIZE = float(max(H, W))


def _is(cell, obj):
    return (cell[..., 0] == obj[0]) & (cell[..., 1] == obj[1])


def _locate(grid, obj):
    mask = _is(grid, obj)
    count = jnp.sum(mask)
    ys, xs = jnp.indices(mask.shape)
    pos = jnp.stack([jnp.sum(ys * mask), jnp.sum(xs * mask)]) / jnp.maximum(count, 1)
    return pos.astype(jnp.float32), (count > 0).astype(jnp.float32)


def _agent(state):
    return state.agent.position.astype(jnp.float32)


def _holding(state):
    return _is(state.agent.pocket, CARRY).astype(jnp.float32)


def _front(state):
    cell = jnp.clip(state.agent.position + DIRS[state.agent.direction], 0, jnp.array([H - 1, W - 1]))
    return cell, state.grid[cell[0], cell[1]]


def _aim(state):
    # Where to go now: the object while the pocket is empty, the target once carrying it.
{aim_body}


def _dist(state):
    return jnp.sum(jnp.abs(_aim(state) - _agent(state)))


def _bits(mask):
    # a (H, W) mask as one int32 per row (W <= 31)
    return jnp.sum(jnp.where(mask, jnp.left_shift(1, jnp.arange(W, dtype=jnp.int32)), 0), axis=1)


def _spread(rows):
    # the four neighbours of every set cell, on bit rows
    zero = jnp.zeros(1, jnp.int32)
    return (jnp.left_shift(rows, 1) | jnp.right_shift(rows, 1)
            | jnp.concatenate([rows[1:], zero]) | jnp.concatenate([zero, rows[:-1]]))


def _walk(state, cells):
    # Steps from each of cells (N, 2) to where the agent acts next, walking round walls
    # and through doors (the straight-line distance points into the walls between rooms):
    # a breadth-first search on bit rows, one ring per iteration. One step short of the
    # goal, facing it, is where to pick up or put down.
    tiles = state.grid[..., 0]
    free = _bits((tiles == FLOOR) | (tiles == DOOR_CLOSED) | (tiles == DOOR_OPEN))
    reach = {walk_goal}
    far = 4 * SIZE

    def found(rows):
        return (jnp.right_shift(rows[cells[:, 0]], cells[:, 1]) & 1) == 1

    def ring(i, carry):
        rows, steps = carry
        rows = rows | (_spread(rows) & free)
        return rows, jnp.where((steps == far) & found(rows), i + 1.0, steps)

    steps = jnp.where(found(reach), 0.0, far)
    return jax.lax.fori_loop(0, 2 * (H + W), ring, (reach, steps))[1]


def _path(state):
    # (steps to the aim, how much a step forward / right / back / left shortens them)
    pos = state.agent.position
    cells = jnp.clip(pos + DIRS[(state.agent.direction + jnp.arange(4)) % 4], 0,
                     jnp.array([H - 1, W - 1]))
    d = _walk(state, jnp.concatenate([pos[None], cells]))
    return d[0], jnp.clip(d[0] - d[1:], -1.0, 1.0)


def _ego(state, pos):
    # (forward, right) offset of pos in the agent's own frame
    rel = pos - _agent(state)
    fwd = DIRS[state.agent.direction]
    right = DIRS[(state.agent.direction + 1) % 4]
    return jnp.stack([jnp.dot(rel, fwd), jnp.dot(rel, right)])


def _flags(state, pos):
    rel = pos - _agent(state)
    return jnp.stack([rel[0] < 0, rel[0] > 0, rel[1] < 0, rel[1] > 0]).astype(jnp.float32)


def _view(state, k):
    grid = jnp.pad(state.grid, ((k, k), (k, k), (0, 0)))
    y, x, d = state.agent.position[0] + k, state.agent.position[1] + k, state.agent.direction
    corners = jnp.array([[y - k + 1, x - k // 2], [y - k // 2, x], [y, x - k // 2],
                         [y - k // 2, x - k + 1]])
    view = jax.lax.dynamic_slice(grid, (corners[d, 0], corners[d, 1], 0), (k, k, 2))
    view = jnp.stack([view, jnp.rot90(view, 1), jnp.rot90(view, 2), jnp.rot90(view, 3)])[d]
    return view


def _seen(state, k):
    view = _view(state, k)
    return jnp.stack([_is(view, PICK), _is(view, {seen_second}), view[..., 0] == WALL], -1)


def _front_features(state):
    _, cell = _front(state)
    return jnp.stack([cell[0] / 12.0, cell[1] / 11.0, _is(cell, PICK), _is(cell, {seen_second}),
                      cell[0] == FLOOR]).astype(jnp.float32)


def _facing(state):
    # Facing what to act on now: the object to pick up, or a free cell next to the target.
{facing_body}


def _met(state, action, next_state):
    # The task's goal, as the environment checks it.
{met_body}
'''

_AIM_HOLD = "    return _locate(state.grid, PICK)[0]"
_AIM_NEAR = """    pick, _ = _locate(state.grid, PICK)
    target, _ = _locate(state.grid, TARGET)
    return jnp.where(_holding(state) > 0, target, pick)"""
_WALK_HOLD = "_bits(_is(state.grid, PICK))"
# Carrying, the goal is a floor cell next to the target: a door beside it takes no drop.
_WALK_NEAR = """jnp.where(_holding(state) > 0,
                      _spread(_bits(_is(state.grid, TARGET))) & _bits(state.grid[..., 0] == FLOOR),
                      _bits(_is(state.grid, PICK)))"""
_FACING_HOLD = """    _, cell = _front(state)
    return _is(cell, PICK)"""
_FACING_NEAR = """    pos, cell = _front(state)
    around = state.grid[jnp.clip(pos[0] + DIRS[:, 0], 0, H - 1), jnp.clip(pos[1] + DIRS[:, 1], 0, W - 1)]
    free_by_target = (cell[0] == FLOOR) & jnp.any(_is(around, TARGET))
    return jnp.where(_holding(state) > 0, free_by_target, _is(cell, PICK))"""
_MET_HOLD = "    return (action == 3) & _is(next_state.agent.pocket, PICK)"
_MET_NEAR = """    pos, cell = _front(next_state)
    grid = next_state.grid
    around = grid[jnp.clip(pos[0] + DIRS[:, 0], 0, H - 1), jnp.clip(pos[1] + DIRS[:, 1], 0, W - 1)]
    near = (_is(cell, CARRY) & jnp.any(_is(around, TARGET))) | (
        _is(cell, TARGET) & jnp.any(_is(around, CARRY)))
    return (action == 4) & near"""


def _head(genome: dict, hints: dict) -> str:
    """The module-level helpers a program of ``genome`` calls."""
    near = bool(hints.get("target"))
    others = tuple(_obj(hints, o) for o in hints.get("others", []))
    head = _PREAMBLE.format(
        pick=_obj(hints, hints.get("pick")), carry=_obj(hints, hints.get("carry")),
        target=_obj(hints, hints.get("target")),
        no_target="" if near else " (none: holding PICK is the goal)", others=others,
        aim_body=_AIM_NEAR if near else _AIM_HOLD,
        facing_body=_FACING_NEAR if near else _FACING_HOLD,
        met_body=_MET_NEAR if near else _MET_HOLD,
        seen_second="TARGET" if near else "PICK",
        walk_goal=_WALK_NEAR if near else _WALK_HOLD,
    )
    return head + _stage_block(genome, hints)


# What compute_reward computes before its terms (the terms read these names).
_REWARD_START = """\
    same = _holding(state) == _holding(next_state)  # no phase change this step
    d0, d1 = _dist(state), _dist(next_state)
    met = _met(state, action, next_state)
"""
# Only a genome with the walking-distance term pays for its search.
_WALK = "    p0, p1 = _path(state)[0], _path(next_state)[0]\n"


def render(genome: dict, hints: dict) -> str:
    terms = genome["reward"]
    obs_lines = "\n".join(f"        jnp.ravel({_feature_code(f)}),  # {f}" for f in genome["obs"])
    rew_lines = (_WALK if "path" in terms else "") + "\n".join(
        f"    reward = reward + {_term_code(t, repr(float(w)))}  # {t}" for t, w in terms.items())
    summary = json.dumps(genome, sort_keys=True)
    return (f"# Written by LIMEN's offline mutator from the genome {summary}\n"
            + _head(genome, hints) + f'''

def get_observation(state):
    parts = [
{obs_lines}
    ]
    return jnp.concatenate([p.astype(jnp.float32) for p in parts])


def compute_reward(state, action, next_state):
{_REWARD_START}    reward = jnp.float32(0.0)
{rew_lines}
    return jnp.asarray(reward, jnp.float32)
''')


def render_library(hints: dict) -> str:
    """Every feature and every term of the library as one program (limen/genomes/):
    ``library_features()`` gives one function per feature, ``f(state)``, the feature as
    ``get_observation`` casts it, and ``library_terms()`` one per term,
    ``t(state, action, next_state, w)``, the term as ``compute_reward`` adds it at weight
    ``w``; both in library order. Apart, so a genome computes only its own genes."""
    features, terms = feature_names(hints), list(reward_terms(hints))
    everything = {"obs": features, "reward": dict.fromkeys(terms, 1.0)}
    blocks = []
    for i, f in enumerate(features):
        blocks.append(f"def feature_{i}(state):  # {f}\n"
                      f"    return jnp.ravel({_feature_code(f)}).astype(jnp.float32)\n")
    for j, t in enumerate(terms):
        walk = _WALK if t == "path" else ""
        blocks.append(f"def term_{j}(state, action, next_state, w):  # {t}\n"
                      f"{_REWARD_START}{walk}    return {_term_code(t, 'w')}\n")
    listing = (f"def library_features():\n    return ("
               + "".join(f"feature_{i}, " for i in range(len(features))) + ")\n\n\n"
               f"def library_terms():\n    return ("
               + "".join(f"term_{j}, " for j in range(len(terms))) + ")\n")
    return ("# LIMEN's offline library: every feature and term, weights as data\n"
            + _head(everything, hints) + "\n\n" + "\n\n".join(blocks) + "\n\n" + listing)


# --- stages: goals reached through a chain (obtain one object, then use it with another)

STAGE_KEYS = {"obtain", "pick", "bring", "near"}
DEFAULT_GAMMA = 0.99  # PPOConfig's discount, which the gridworld tasks keep


def stages(hints: dict) -> list[dict]:
    """The task's stages, checked; fewer than two is no chain, so none."""
    listed = list(hints.get("stages") or [])
    for i, stage in enumerate(listed):
        _check_stage(i, stage, hints)
    return listed if len(listed) >= 2 else []


def _check_stage(i: int, stage, hints: dict) -> None:
    where = f"the task's offline hints: stages[{i}]"
    if not isinstance(stage, dict) or not stage:
        raise ValueError(f"{where} must be a dict (see limen/mutators/xland_genes.py)")
    unknown = set(stage) - STAGE_KEYS
    if unknown:
        raise ValueError(f"{where} has unknown keys {sorted(unknown)}; known: {sorted(STAGE_KEYS)}")
    if not ("obtain" in stage or "bring" in stage):
        raise ValueError(f"{where} names neither 'obtain' nor 'bring'")
    if ("bring" in stage) != ("near" in stage):
        raise ValueError(f"{where}: 'bring' and 'near' go together")
    if "pick" in stage and "bring" in stage:
        raise ValueError(f"{where}: an object is either picked up or made, not both")
    for key in STAGE_KEYS & set(stage):
        try:
            _obj(hints, stage[key])
        except (KeyError, TypeError, IndexError):
            raise ValueError(f"{where}[{key!r}] = {stage[key]!r} is not a (tile, colour) pair "
                             "of known names") from None


def _stage_objects(stage: dict) -> list:
    """The objects the agent works with in a stage, in the order it reaches them."""
    if "bring" in stage:
        return [stage["bring"], stage["near"]]
    return [stage.get("pick", stage["obtain"])]


def stage_feature_names(hints: dict) -> list[str]:
    chain = stages(hints)
    if not chain:
        return []
    names = ["stage", "stage_aim"]
    for k in range(len(chain)):
        names += [f"stage{k}_rel", f"stage{k}_ego", f"stage{k}_dist"]
    return names


def stage_reward_terms(hints: dict) -> dict[str, float]:
    chain = stages(hints)
    if not chain:
        return {}
    terms = {f"stage{k}_progress": 0.5 for k in range(len(chain))}
    terms["stage_advance"] = 0.5
    return terms


def is_stage_gene(name: str) -> bool:
    return name == "stage" or name.startswith("stage_") or (
        name.startswith("stage") and name[5:6].isdigit())


def _stage_feature_code(name: str) -> str:
    if name == "stage":
        return "jax.nn.one_hot(jnp.minimum(_stage(state), N_STAGES - 1), N_STAGES)"
    if name == "stage_aim":
        return "_stage_aim_features(state)"
    head, kind = name.split("_", 1)
    k = int(head[5:])
    return {
        "rel": f"_stage_rel(state, STAGE_OBJECTS[{k}])",
        "ego": f"_stage_ego(state, STAGE_OBJECTS[{k}])",
        "dist": f"_far(state, _aim{k}(state))[None]",
    }[kind]


def _stage_term_code(name: str, w: str) -> str:
    # Potential differences, gamma * P(s') - P(s): summed over a loop they pay nothing
    # (up to the discount), so a policy cannot farm them by undoing and redoing a stage.
    potential = "_advance" if name == "stage_advance" else f"_progress{int(name[5:].split('_')[0])}"
    return f"{w} * (GAMMA * {potential}(next_state) - {potential}(state))"


_STAGE_HELPERS = '''

# The goal's stages (from the task's hints): what each one works with, and the discount
# of the potential terms.
N_STAGES = {n}
STAGE_OBJECTS = {objects}
GAMMA = {gamma!r}


def _where(state, obj):
    # Where obj is, on the grid or in the agent's hands, and whether it is anywhere.
    pos, on_grid = _locate(state.grid, obj)
    held = _is(state.agent.pocket, obj).astype(jnp.float32)
    return jnp.where(held > 0, _agent(state), pos), jnp.maximum(on_grid, held)


def _far(state, pos):
    # Grid distance from the agent to pos, as a fraction of the largest.
    return jnp.minimum(jnp.sum(jnp.abs(pos - _agent(state))) / (2 * SIZE), 1.0)


def _next_to(grid, a, b):
    # Some a lies on a cell beside some b.
    beside = jnp.pad(_is(grid, b), 1)
    beside = beside[:-2, 1:-1] | beside[2:, 1:-1] | beside[1:-1, :-2] | beside[1:-1, 2:]
    return jnp.any(_is(grid, a) & beside)


def _stage_rel(state, objects):
    # (dy, dx, present) of each of a stage's objects, relative to the agent
    return jnp.concatenate([jnp.append((p - _agent(state)) / SIZE, here)
                            for p, here in (_where(state, o) for o in objects)])


def _stage_ego(state, objects):
    return jnp.concatenate([_ego(state, _where(state, o)[0]) / SIZE for o in objects])
{stage_functions}

def _stage(state):
    # The stage the episode is in: one past the last stage done. A later stage done
    # counts the earlier ones done too, as their objects may be used up.
    done = jnp.stack([{dones}])
    return jnp.max(jnp.where(done, jnp.arange(1, N_STAGES + 1), 0))


def _stage_aim_features(state):
    # The current stage's aim: (forward, right) offset and distance.
    aim = jnp.stack([{aims}])[jnp.minimum(_stage(state), N_STAGES - 1)]
    return jnp.append(_ego(state, aim) / SIZE, _far(state, aim))


def _advance(state):
    return _stage(state) / N_STAGES
'''

# One stage's functions: ``_done<k>`` (the stage is complete in this state), ``_aim<k>``
# (where to go now within it) and ``_progress<k>`` (its potential: 0 before it, rising to 1
# while it is worked through, 1 after).
_PICK_STAGE = '''

def _done{k}(state):
    return _is(state.agent.pocket, {obtain})


def _aim{k}(state):
    return _where(state, {pick})[0]


def _within{k}(state):
    return 1.0 - _far(state, _aim{k}(state))
'''
_BRING_STAGE = '''

def _done{k}(state):
    return {done}


def _aim{k}(state):
    carrying = _is(state.agent.pocket, {bring})
    return jnp.where(carrying, _where(state, {near})[0], _where(state, {bring})[0])


def _within{k}(state):
    # half for getting hold of {bring}, half for carrying it to {near}
    carrying = _is(state.agent.pocket, {bring}).astype(jnp.float32)
    return 0.5 * carrying + 0.5 * (1.0 - _far(state, _aim{k}(state)))
'''
_PROGRESS = '''

def _progress{k}(state):
    stage = _stage(state)
    return jnp.where(stage > {k}, 1.0, jnp.where(stage == {k}, _within{k}(state), 0.0))
'''


def _stage_code(k: int, stage: dict, hints: dict) -> str:
    ids = {key: _obj(hints, pair) for key, pair in stage.items()}
    if "bring" not in stage:
        return _PICK_STAGE.format(k=k, obtain=ids["obtain"], pick=ids.get("pick", ids["obtain"])
                                  ) + _PROGRESS.format(k=k)
    if "obtain" in stage:  # made by a rule: it appears on the grid where the work is done
        done = (f"_is(state.agent.pocket, {ids['obtain']}) | "
                f"(_locate(state.grid, {ids['obtain']})[1] > 0)")
    else:
        done = f"_next_to(state.grid, {ids['bring']}, {ids['near']})"
    return _BRING_STAGE.format(k=k, done=done, bring=ids["bring"], near=ids["near"]
                               ) + _PROGRESS.format(k=k)


def _stage_block(genome: dict, hints: dict) -> str:
    """The stage helpers, only where the genome uses a stage gene (so a genome without
    one renders as it would for a task without stages)."""
    used = [g for g in list(genome["obs"]) + list(genome["reward"]) if is_stage_gene(g)]
    if not used:
        return ""
    chain = stages(hints)
    if not chain:
        raise ValueError(f"the genome names stage genes {used}, but the task's offline hints "
                         "list no stages (was the task file changed?)")
    objects = tuple(tuple(_obj(hints, o) for o in _stage_objects(s)) for s in chain)
    return _STAGE_HELPERS.format(
        n=len(chain), objects=objects, gamma=float(hints.get("gamma", DEFAULT_GAMMA)),
        stage_functions="".join(_stage_code(k, s, hints) for k, s in enumerate(chain)),
        dones=", ".join(f"_done{k}(state)" for k in range(len(chain))),
        aims=", ".join(f"_aim{k}(state)" for k in range(len(chain))))
