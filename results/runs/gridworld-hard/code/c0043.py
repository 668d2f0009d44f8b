# candidate c0043

# Written by LIMEN's offline mutator from the genome {"obs": ["seen3", "front", "pocket", "pair", "aim_ego", "rel_other1", "obj_target"], "reward": {"facing": 0.1, "sparse": 2.0, "step": 0.005}}
import jax
import jax.numpy as jnp

PICK = (5, 3)  # the object to pick up (tile, colour)
CARRY = (3, 2)  # what the pocket holds once it is picked up
TARGET = (11, 5)  # put CARRY down next to this
OTHERS = ((3, 4), (4, 8))  # distractors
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
    pick, _ = _locate(state.grid, PICK)
    target, _ = _locate(state.grid, TARGET)
    return jnp.where(_holding(state) > 0, target, pick)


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
    reach = jnp.where(_holding(state) > 0,
                      _spread(_bits(_is(state.grid, TARGET))) & _bits(state.grid[..., 0] == FLOOR),
                      _bits(_is(state.grid, PICK)))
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
    return jnp.stack([_is(view, PICK), _is(view, TARGET), view[..., 0] == WALL], -1)


def _front_features(state):
    _, cell = _front(state)
    return jnp.stack([cell[0] / 12.0, cell[1] / 11.0, _is(cell, PICK), _is(cell, TARGET),
                      cell[0] == FLOOR]).astype(jnp.float32)


def _facing(state):
    # Facing what to act on now: the object to pick up, or a free cell next to the target.
    pos, cell = _front(state)
    around = state.grid[jnp.clip(pos[0] + DIRS[:, 0], 0, H - 1), jnp.clip(pos[1] + DIRS[:, 1], 0, W - 1)]
    free_by_target = (cell[0] == FLOOR) & jnp.any(_is(around, TARGET))
    return jnp.where(_holding(state) > 0, free_by_target, _is(cell, PICK))


def _met(state, action, next_state):
    # The task's goal, as the environment checks it.
    pos, cell = _front(next_state)
    grid = next_state.grid
    around = grid[jnp.clip(pos[0] + DIRS[:, 0], 0, H - 1), jnp.clip(pos[1] + DIRS[:, 1], 0, W - 1)]
    near = (_is(cell, CARRY) & jnp.any(_is(around, TARGET))) | (
        _is(cell, TARGET) & jnp.any(_is(around, CARRY)))
    return (action == 4) & near


def get_observation(state):
    parts = [
        jnp.ravel(_seen(state, 3)),  # seen3
        jnp.ravel(_front_features(state)),  # front
        jnp.ravel(jnp.stack([state.agent.pocket[0] / 12.0, state.agent.pocket[1] / 11.0, _holding(state)])),  # pocket
        jnp.ravel((_locate(state.grid, TARGET)[0] - _locate(state.grid, PICK)[0]) / SIZE),  # pair
        jnp.ravel(_ego(state, _aim(state)) / SIZE),  # aim_ego
        jnp.ravel((_locate(state.grid, OTHERS[1])[0] - _agent(state)) / SIZE),  # rel_other1
        jnp.ravel(jnp.append(_locate(state.grid, TARGET)[0] / (SIZE - 1), _locate(state.grid, TARGET)[1])),  # obj_target
    ]
    return jnp.concatenate([p.astype(jnp.float32) for p in parts])


def compute_reward(state, action, next_state):
    same = _holding(state) == _holding(next_state)  # no phase change this step
    d0, d1 = _dist(state), _dist(next_state)
    met = _met(state, action, next_state)
    reward = jnp.float32(0.0)
    reward = reward + 2.0 * jnp.where(met, 1.0 - 0.9 * next_state.step_num / MAX_STEPS, 0.0)  # sparse
    reward = reward + -0.005  # step
    reward = reward + 0.1 * same * (_facing(next_state).astype(jnp.float32) - _facing(state))  # facing
    return jnp.asarray(reward, jnp.float32)
