"""One step of a trajectory as (topic, message type, CDR bytes): the topic layout that
limen/rosio/bags.py documents, apart from the bag files so that robot-mode encoding
(limen/rosio/robot_bags.py) builds on it without importing the bags."""

from __future__ import annotations

import numpy as np

from limen.rosio import cdr

JOINT_FIELDS = ("qpos", "qvel")


def topic(task: str, name: str) -> str:
    """ROS names allow no '-': task go1-push publishes under /limen/go1_push/."""
    return f"/limen/{task.replace('-', '_')}/{name}"


def raw_field_topic(task: str, name: str) -> str:
    return topic(task, "joint_states") if name in JOINT_FIELDS else topic(task, f"raw/{name}")


class Encoder:
    """Turns one step of a trajectory into (topic, msgtype, CDR bytes) triples."""

    def __init__(self, task: str, raw_names, joint_names=None):
        self.task = task
        self.raw_names = [n for n in raw_names if n not in JOINT_FIELDS]
        self.joint_names = joint_names
        self.topics = {n: raw_field_topic(task, n) for n in self.raw_names}
        self.joints, self.obs, self.action, self.reward = (
            topic(task, n) for n in ("joint_states", "obs", "action", "reward"))

    @staticmethod
    def array(label: str, value, stamp_ns: int | None = None) -> tuple[str, bytes]:
        """A raw field: float64 for float fields, int32 for integer and bool ones."""
        a = np.asarray(value)
        if a.dtype.kind == "f":
            return "std_msgs/msg/Float64MultiArray", cdr.multiarray(label, a, np.float64, stamp_ns)
        return "std_msgs/msg/Int32MultiArray", cdr.multiarray(label, a, np.int32, stamp_ns)

    def step(self, traj, i: int, stamp_ns: int,
             stamped: bool = False) -> list[tuple[str, str, bytes]]:
        """Step ``i``'s messages; past the last action (the final state) only raw fields.
        ``stamped`` (live streams): raw arrays also carry the step stamp in their layout
        (``limen.robot.phi``), as JointState does in its header; bags have their log times."""
        out = []
        if "qpos" in traj.raw:
            qpos = np.asarray(traj.raw["qpos"][i]).reshape(-1)
            qvel = traj.raw["qvel"][i] if "qvel" in traj.raw else np.zeros(0)
            names = self.joint_names or [f"q{j}" for j in range(len(qpos))]
            out.append((self.joints, "sensor_msgs/msg/JointState",
                        cdr.joint_state(stamp_ns, names, qpos, qvel)))
        for name in self.raw_names:
            out.append((self.topics[name], *self.array(name, traj.raw[name][i],
                                                       stamp_ns if stamped else None)))
        return out + self.outputs(traj, i)

    def outputs(self, traj, i: int) -> list[tuple[str, str, bytes]]:
        """Step ``i``'s obs, action and reward (none past the last action)."""
        if i >= traj.steps:
            return []
        f32a = "std_msgs/msg/Float32MultiArray"
        act = np.asarray(traj.action[i]).reshape(-1)
        return [(self.obs, f32a, cdr.multiarray("obs", traj.obs[i], np.float32)),
                (self.action, f32a, cdr.multiarray("action", act, np.float32)),
                (self.reward, "std_msgs/msg/Float32", cdr.float32(float(traj.reward[i])))]
