"""A robot-mode episode as ROS 2 messages: what the robot's drivers publish, and apart,
clearly named, what only the simulator knows (for scoring).

Per step, on ``/limen/<task>/...``:

    robot/<message>      the task's SENSOR_MESSAGES (sensor_msgs/JointState, Imu,
                         nav_msgs/Odometry, geometry_msgs/PointStamped ...): the sensors
                         as the sensor model read them, as a robot driver publishes them
    privileged/<field>   std_msgs/msg/Float64MultiArray (Int32 for integer fields): every
                         raw field of the simulator state, for the reward and the success
                         metric; a robot has none of these (a bag of a robot may lack them)
    obs, action, reward  as in limen.rosio.bags

A robot-side φ reads only the ``robot/`` topics (live, the ``phi`` node with
``observe:=robot``; offline, ``limen score``), so what it did on the robot and what it did
here are the same computation.
"""

from __future__ import annotations

import numpy as np

from limen.rosio.encoder import Encoder, topic


def robot_topic(task: str, message: str) -> str:
    return topic(task, f"robot/{message}")


def privileged_topic(task: str, field: str) -> str:
    return topic(task, f"privileged/{field}")


def sensor_messages(task):
    """The task's :class:`limen.rosio.sensor_msgs.SensorMessages` (robot mode)."""
    from limen.rosio.sensor_msgs import SensorMessages

    if not task.sensors or not task.sensor_messages:
        raise ValueError(f"task {task.name} declares no SENSORS and SENSOR_MESSAGES: it has no "
                         "robot-side messages")
    return SensorMessages(task.sensors, task.sensor_messages)


class RobotEncoder(Encoder):
    """One step of a robot-mode trajectory (``traj.sensed`` set) as (topic, type, CDR)."""

    def __init__(self, task, raw_names, start_ns: int = 0):
        super().__init__(task.name, raw_names)
        self.messages = sensor_messages(task)
        self.start_ns = start_ns
        self.privileged = {n: privileged_topic(task.name, n) for n in raw_names}
        self.robot = {m: robot_topic(task.name, m) for m in self.messages.names}

    def sensors(self, readings: dict, stamp_ns: int) -> list:
        """The robot's messages of one step, from its sensor readings."""
        from limen.rosio.sensor_msgs import full_type

        return [(self.robot[m], full_type(t), data)
                for m, t, data in self.messages.encode(readings, stamp_ns, self.start_ns)]

    def step(self, traj, i: int, stamp_ns: int, stamped: bool = False) -> list:
        out = self.sensors({n: v[i] for n, v in traj.sensed.items()}, stamp_ns)
        for name, tp in self.privileged.items():
            out.append((tp, *self.array(name, traj.raw[name][i], stamp_ns if stamped else None)))
        return out + self.outputs(traj, i)


def last_actions(actions, steps: int, shape) -> np.ndarray:
    """A node-supplied sensor over T+1 states: the action sent before each (zeros first)."""
    a = np.asarray(actions, np.float32).reshape((len(actions),) + tuple(shape))
    return np.concatenate([np.zeros((1,) + tuple(shape), np.float32), a])[:steps + 1]


def decode_sensed(task, series: dict, start_ns: int, actions) -> dict:
    """sensor -> (T+1, ...) from the bag's ``robot/<message>`` CDR bytes, in step order;
    a sensor in no message is the last action, as the robot-side node supplies it."""
    messages = sensor_messages(task)
    rows: dict[str, list] = {}
    for m in messages.names:
        for data in series.get(f"robot/{m}", []):
            values, _ = messages.decode(m, data, start_ns)
            for n, v in values.items():
                rows.setdefault(n, []).append(v.astype(np.float32))
    out = {n: np.stack(v) for n, v in rows.items()}
    steps = len(next(iter(out.values()))) - 1
    for n in messages.node_supplied:
        out[n] = last_actions(actions, steps, task.sensors[n].shape)
    return {n: out[n] for n in task.sensors}
