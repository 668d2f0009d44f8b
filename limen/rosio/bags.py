"""Trajectories as ROS 2 messages and rosbag2 MCAP bags: the one place the mapping lives.

A trajectory is per-step named raw arrays plus the evolved observation, the action
and the reward (:class:`Trajectory`). Per step, on ``/limen/<task>/...`` (``-`` in the task name becomes ``_``):

    joint_states   sensor_msgs/msg/JointState      position = qpos, velocity = qvel (if the task has them)
    raw/<field>    std_msgs/msg/Float64MultiArray  every other float raw field, row-major,
                   std_msgs/msg/Int32MultiArray    integer/bool fields; layout dims = the field's shape
    obs            std_msgs/msg/Float32MultiArray  φ(state); one layout dim labelled "obs"
    action         std_msgs/msg/Float32MultiArray  the policy's action (a discrete one as one value)
    reward         std_msgs/msg/Float32            R(s_t, a_t, s_t+1)

Messages of one step are written in that order with the same timestamp
(``start + t * dt``). A trajectory of T actions has T+1 raw states (the states acted
in, then the final one): the last stamp carries only the raw fields. Bytes are CDR
encoded by :mod:`limen.rosio.cdr`, byte for byte as ``rosbags`` encodes them (``rclpy``'s
``serialize_message`` adds trailing bytes that other readers reject), and the same
bytes are what a node publishes live, so a bag and the live stream agree (live raw
arrays add one layout dim, their step stamp: :mod:`limen.rosio.stamps`). Bags are
written by ``rosbags``; tests read them with the official ``mcap`` + ``mcap_ros2``.
A bag's custom metadata names the candidate, task, success, steps and dt.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from limen.rosio import cdr
# re-exported: where the topic layout lives (limen/rosio/encoder.py)
from limen.rosio.encoder import JOINT_FIELDS, Encoder, raw_field_topic, topic  # noqa: F401



@dataclass
class Trajectory:
    """One recorded episode of T actions, wherever it was recorded: a rollout
    (:func:`limen.jobs.rollout.rollout`), a robot's episode, a bag read back."""

    raw: dict  # field -> (T+1, ...) array: the states acted in, then the final state
    obs: np.ndarray  # (T, obs_dim) float32: φ of the states acted in
    action: np.ndarray  # (T,) or (T, action_dim): the actions applied
    reward: np.ndarray  # (T,): R's value
    success: bool
    meta: dict = field(default_factory=dict)  # what a bag keeps of it (candidate, task, ...)
    metric: dict = field(default_factory=dict)  # the task's summary (task.score_raw), if scored
    # robot mode: sensor -> (T+1, ...) what the robot's sensors read, φ's only input
    sensed: dict | None = None

    @property
    def steps(self) -> int:
        return len(self.obs)


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def raw_msgtype(dtype) -> str:
    kind = np.dtype(dtype).kind
    return "std_msgs/msg/Float64MultiArray" if kind == "f" else "std_msgs/msg/Int32MultiArray"


def task_raw_fields(task) -> dict:
    """name -> (shape, dtype) of a task's raw state, from its ``RAW_FIELDS``."""
    fields = getattr(task, "raw_fields", None)
    if fields is None:
        for mod in list(sys.modules.values()):
            if getattr(mod, "TASK", None) is task and hasattr(mod, "RAW_FIELDS"):
                fields = mod.RAW_FIELDS
                break
    if fields is None:
        raise ValueError(f"task {task.name} defines no RAW_FIELDS: it cannot be bridged to ROS")
    return {k: (tuple(v[0]), np.dtype(v[1])) if isinstance(v, tuple) and len(v) == 2
            and isinstance(v[0], tuple) else (tuple(v), np.dtype(np.float64))
            for k, v in fields.items()}


def encode_obs(obs) -> bytes:
    """One observation vector as Float32MultiArray CDR (what ``phi`` publishes)."""
    return cdr.multiarray("obs", np.asarray(obs).reshape(-1), np.float32)


def write_bag(path, traj: Trajectory, task: str, dt: float = 0.05, start_ns: int = 0,
              joint_names=None) -> Path:
    """One trajectory as one rosbag2 MCAP bag directory (metadata.yaml + .mcap). A
    robot-mode trajectory (``traj.sensed``) goes as the robot's standard messages plus
    the simulator's privileged fields (:mod:`limen.rosio.robot_bags`)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = Path(path)
    start_ns = start_ns or 1_700_000_000 * 10**9
    ts = _typestore()
    robot = {}
    if traj.sensed is not None:
        from limen.rosio.robot_bags import RobotEncoder
        from limen.core.task import load_task
        enc = RobotEncoder(load_task(task, "robot"), list(traj.raw.keys()), start_ns)
        robot = {"observe": "robot", "start_ns": str(start_ns)}
    else:
        enc = Encoder(task, traj.raw.keys(), joint_names)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        meta = {"task": task, "steps": str(traj.steps), "success": str(bool(traj.success)).lower(),
                "dt": repr(float(dt)), "raw_fields": ",".join(traj.raw.keys()), **robot,
                **{k: str(v) for k, v in traj.meta.items()}}
        for k, v in meta.items():
            w.set_custom_data(f"limen.{k}", v)
        conns = {}
        rows = len(next(iter(traj.raw.values()))) if traj.raw else traj.steps
        for i in range(max(rows, traj.steps)):
            stamp = start_ns + int(round(i * dt * 1e9))
            for tp, mt, data in enc.step(traj, i, stamp):
                if tp not in conns:
                    conns[tp] = w.add_connection(tp, mt, typestore=ts)
                w.write(conns[tp], stamp, data)
    return path


def bag_meta(path) -> dict:
    """The bag's ``limen.*`` custom metadata (from metadata.yaml, rosbag2's own format)."""
    import yaml

    info = yaml.safe_load((Path(path) / "metadata.yaml").read_text())
    custom = info["rosbag2_bagfile_information"].get("custom_data") or {}
    return {k.removeprefix("limen."): v for k, v in custom.items() if k.startswith("limen.")}


def read_bag(path) -> Trajectory:
    """A bag written by :func:`write_bag` back into a Trajectory (raw fields reshaped)."""
    from rosbags.rosbag2 import Reader

    ts = _typestore()
    custom = bag_meta(path)
    with Reader(path) as r:
        task = custom["task"]
        series: dict[str, list] = {}
        robot = custom.get("observe") == "robot"
        for conn, _, data in r.messages():
            name = conn.topic.removeprefix(topic(task, ""))
            if robot and name.startswith("robot/"):  # decoded below, by the task's mapping
                series.setdefault(name, []).append(bytes(data))
                continue
            msg = ts.deserialize_cdr(data, conn.msgtype)
            if conn.msgtype == "sensor_msgs/msg/JointState":
                series.setdefault("qpos", []).append(np.asarray(msg.position))
                series.setdefault("qvel", []).append(np.asarray(msg.velocity))
            elif conn.msgtype == "std_msgs/msg/Float32":
                series.setdefault(name, []).append(msg.data)
            else:
                shape = tuple(d.size for d in msg.layout.dim)  # () for a scalar
                series.setdefault(name, []).append(np.asarray(msg.data).reshape(shape))
    raw, sensed = {}, None
    for name in custom.get("raw_fields", "").split(","):
        if name:
            key = (f"privileged/{name}" if robot else
                   name if name in JOINT_FIELDS else f"raw/{name}")
            raw[name] = np.stack(series[key])
    action = np.stack(series["action"])
    if robot:
        from limen.rosio.robot_bags import decode_sensed
        from limen.core.task import load_task
        sensed = decode_sensed(load_task(task, "robot"), series, int(custom["start_ns"]),
                               action)
    return Trajectory(raw=raw, obs=np.stack(series["obs"]).astype(np.float32),
                      action=action[:, 0] if action.shape[1] == 1 else action,
                      reward=np.asarray(series["reward"], np.float32),
                      success=custom.get("success") == "true",
                      meta={k: v for k, v in custom.items()}, sensed=sensed)
