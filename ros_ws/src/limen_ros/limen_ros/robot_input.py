"""The ``phi`` node's input in robot mode (``observe:=robot``): the robot's own standard
messages (sensor_msgs/JointState, Imu, nav_msgs/Odometry, geometry_msgs/PointStamped ...
as the task's SENSOR_MESSAGES list them), on topics that are parameters
(``<message>_topic``; config/go1.yaml and config/panda.yaml name a robot's), decoded by
hand (``limen.rosio.sensor_msgs``) into the sensors φ reads. A φ that reads anything but
the sensors is refused at start, naming the field (``limen.robot.phi.refuse_unsensed``).
"""

from __future__ import annotations

import importlib

import numpy as np

from limen_ros._common import STREAM_QOS


class RobotInput:
    def __init__(self, node, task, p: dict):
        from limen.robot.phi import FrameAssembler, SensedPhi
        from limen.rosio.robot_bags import robot_topic, sensor_messages
        from limen.rosio.sensor_msgs import full_type

        self.node = node
        self.messages = m = sensor_messages(task)
        carried = {n: (tuple(task.sensors[n].shape), np.dtype(np.float64))
                   for name in m.names for n in m.sensors_in(name)}
        self.assembler = FrameAssembler(carried, p["max_skew_s"])
        try:
            self.phi = SensedPhi(p["interface"], task, self.assembler.layout, m.node_supplied)
        except ValueError as e:
            raise SystemExit(f"phi: {e}") from None
        self.last_action = np.zeros(task.action_dim or 1, np.float32)
        self.start_ns = None  # the first stamp seen: the clock sensors count from it
        self.topics = {}
        for name in m.names:
            tp = node.declare_parameter(f"{name}_topic", robot_topic(task.name, name)).value
            pkg, _, cls = full_type(m.types[name]).split("/")
            msg_class = getattr(importlib.import_module(f"{pkg}.msg"), cls)
            node.create_subscription(msg_class, tp, lambda b, n=name: self._on_message(n, b),
                                     STREAM_QOS, raw=True)
            self.topics[name] = tp

    def sent(self, action) -> None:
        """The action just published: as the robot applies it, clipped to [-1, 1]."""
        self.last_action = np.clip(np.asarray(action, np.float32).reshape(-1), -1.0, 1.0)

    def _on_message(self, name: str, data: bytes) -> None:
        try:
            values, stamp = self.messages.decode(name, data, self.start_ns or 0)
            if self.start_ns is None:
                self.start_ns = stamp
                values, stamp = self.messages.decode(name, data, stamp)
        except ValueError as e:
            return self.node._undecodable(f"{name}: {e}")
        for sensor, value in values.items():
            self.node._on_field(sensor, value, stamp if self.node.use_stamps else None)
