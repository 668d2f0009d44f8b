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
in, then the final one): the last stamp carries only the raw fields. Bytes are CDR encoded by ``rosbags`` (``rclpy``'s
``serialize_message`` adds trailing bytes that other readers reject), and the
same bytes are what a node publishes live, so a bag and the live stream agree.
A bag's custom metadata names the candidate, task, success, steps and dt.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

JOINT_FIELDS = ("qpos", "qvel")


@dataclass
class Trajectory:
    raw: dict  # field -> (T+1, ...) array: the states acted in, then the final state
    obs: np.ndarray  # (T, obs_dim) float32
    action: np.ndarray  # (T,) or (T, action_dim)
    reward: np.ndarray  # (T,)
    success: bool
    meta: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return len(self.obs)


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def topic(task: str, name: str) -> str:
    """ROS names allow no '-': task go1-push publishes under /limen/go1_push/."""
    return f"/limen/{task.replace('-', '_')}/{name}"


def raw_field_topic(task: str, name: str) -> str:
    return topic(task, "joint_states") if name in JOINT_FIELDS else topic(task, f"raw/{name}")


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


class Encoder:
    """Turns one step of a trajectory into (topic, msgtype, CDR bytes) triples."""

    def __init__(self, task: str, raw_names, joint_names=None):
        from rosbags.typesys.stores.ros2_jazzy import (
            builtin_interfaces__msg__Time as Time, sensor_msgs__msg__JointState as JointState,
            std_msgs__msg__Float32 as Float32, std_msgs__msg__Float32MultiArray as F32A,
            std_msgs__msg__Float64MultiArray as F64A, std_msgs__msg__Header as Header,
            std_msgs__msg__Int32MultiArray as I32A, std_msgs__msg__MultiArrayDimension as Dim,
            std_msgs__msg__MultiArrayLayout as Layout)
        self.t = dict(Time=Time, JointState=JointState, Float32=Float32, F32A=F32A, F64A=F64A,
                      Header=Header, I32A=I32A, Dim=Dim, Layout=Layout)
        self.ts = _typestore()
        self.task = task
        self.raw_names = list(raw_names)
        self.joint_names = joint_names

    def _layout(self, label: str, shape) -> object:
        t = self.t
        shape = tuple(shape)  # a scalar has no dims (and one value)
        strides = np.cumprod((shape[::-1]))[::-1]
        dims = [t["Dim"](label=label if len(shape) == 1 else f"{label}.{i}", size=int(n),
                         stride=int(s)) for i, (n, s) in enumerate(zip(shape, strides))]
        return t["Layout"](dim=dims, data_offset=0)

    def array(self, label: str, value) -> tuple[str, object]:
        a = np.asarray(value)
        t = self.t
        if a.dtype.kind == "f":
            return "std_msgs/msg/Float64MultiArray", t["F64A"](
                layout=self._layout(label, a.shape), data=a.astype(np.float64).reshape(-1))
        return "std_msgs/msg/Int32MultiArray", t["I32A"](
            layout=self._layout(label, a.shape), data=a.astype(np.int32).reshape(-1))

    def step(self, traj: Trajectory, i: int, stamp_ns: int) -> list[tuple[str, str, bytes]]:
        """Step ``i``'s messages; past the last action (the final state) only raw fields."""
        t, out = self.t, []
        if "qpos" in traj.raw:
            qpos = np.asarray(traj.raw["qpos"][i], np.float64).reshape(-1)
            qvel = (np.asarray(traj.raw["qvel"][i], np.float64).reshape(-1)
                    if "qvel" in traj.raw else np.zeros(0))
            names = self.joint_names or [f"q{j}" for j in range(len(qpos))]
            header = t["Header"](stamp=t["Time"](sec=stamp_ns // 10**9,
                                                 nanosec=stamp_ns % 10**9), frame_id="")
            msg = t["JointState"](header=header, name=list(names), position=qpos,
                                  velocity=qvel, effort=np.zeros(0))
            out.append((topic(self.task, "joint_states"), "sensor_msgs/msg/JointState", msg))
        for name in self.raw_names:
            if name in JOINT_FIELDS:
                continue
            msgtype, msg = self.array(name, traj.raw[name][i])
            out.append((raw_field_topic(self.task, name), msgtype, msg))
        if i >= traj.steps:
            return [(tp, mt, bytes(self.ts.serialize_cdr(m, mt))) for tp, mt, m in out]
        obs = np.asarray(traj.obs[i], np.float32)
        out.append((topic(self.task, "obs"), "std_msgs/msg/Float32MultiArray",
                    t["F32A"](layout=self._layout("obs", obs.shape), data=obs)))
        act = np.asarray(traj.action[i], np.float32).reshape(-1)
        out.append((topic(self.task, "action"), "std_msgs/msg/Float32MultiArray",
                    t["F32A"](layout=self._layout("action", act.shape), data=act)))
        out.append((topic(self.task, "reward"), "std_msgs/msg/Float32",
                    t["Float32"](data=float(traj.reward[i]))))
        return [(tp, mt, bytes(self.ts.serialize_cdr(m, mt))) for tp, mt, m in out]


def encode_obs(obs) -> bytes:
    """One observation vector as Float32MultiArray CDR (what ``phi`` publishes)."""
    enc = Encoder("x", [])
    obs = np.asarray(obs, np.float32).reshape(-1)
    msg = enc.t["F32A"](layout=enc._layout("obs", obs.shape), data=obs)
    return bytes(enc.ts.serialize_cdr(msg, "std_msgs/msg/Float32MultiArray"))


def write_bag(path, traj: Trajectory, task: str, dt: float = 0.05, start_ns: int = 0,
              joint_names=None) -> Path:
    """One trajectory as one rosbag2 MCAP bag directory (metadata.yaml + .mcap)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = Path(path)
    enc = Encoder(task, traj.raw.keys(), joint_names)
    start_ns = start_ns or 1_700_000_000 * 10**9
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        meta = {"task": task, "steps": str(traj.steps), "success": str(bool(traj.success)).lower(),
                "dt": repr(float(dt)), "raw_fields": ",".join(traj.raw.keys()),
                **{k: str(v) for k, v in traj.meta.items()}}
        for k, v in meta.items():
            w.set_custom_data(f"limen.{k}", v)
        conns = {}
        rows = len(next(iter(traj.raw.values()))) if traj.raw else traj.steps
        for i in range(max(rows, traj.steps)):
            stamp = start_ns + int(round(i * dt * 1e9))
            for tp, mt, data in enc.step(traj, i, stamp):
                if tp not in conns:
                    conns[tp] = w.add_connection(tp, mt, typestore=enc.ts)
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
        for conn, _, data in r.messages():
            msg = ts.deserialize_cdr(data, conn.msgtype)
            name = conn.topic.removeprefix(topic(task, ""))
            if conn.msgtype == "sensor_msgs/msg/JointState":
                series.setdefault("qpos", []).append(np.asarray(msg.position))
                series.setdefault("qvel", []).append(np.asarray(msg.velocity))
            elif conn.msgtype == "std_msgs/msg/Float32":
                series.setdefault(name, []).append(msg.data)
            else:
                shape = tuple(d.size for d in msg.layout.dim)  # () for a scalar
                series.setdefault(name, []).append(np.asarray(msg.data).reshape(shape))
    raw = {}
    for name in custom.get("raw_fields", "").split(","):
        if name:
            key = name if name in JOINT_FIELDS else f"raw/{name}"
            raw[name] = np.stack(series[key])
    action = np.stack(series["action"])
    return Trajectory(raw=raw, obs=np.stack(series["obs"]).astype(np.float32),
                      action=action[:, 0] if action.shape[1] == 1 else action,
                      reward=np.asarray(series["reward"], np.float32),
                      success=custom.get("success") == "true",
                      meta={k: v for k, v in custom.items()})
