"""The ``sim`` node's external-control mode: it steps an episode on the actions a robot-side
policy publishes, as a robot would move, instead of evaluating candidates.

Each step's raw state goes out stamped (``limen.rosio.stamps``); the action for that stamp
(``phi``'s ``phi_action``, or any Float32MultiArray on ``action_topic``; an unstamped one
counts for the current step) is applied with :class:`limen.jobs.rollout.Episode`, the same
stepping :func:`limen.jobs.rollout.rollout` uses. ``rate`` > 0: once the first action has come, a step
every 1/rate s on the action that has arrived, else the previous one again (counted
``missed``; ``round_trip_ms``: how long actions took after their state went out, from
step 1 on, as step 0 waits on discovery);
``rate`` 0: lockstep, each step waits for its action. A state not yet
answered is re-sent every ``resend_s`` (discovery may lose the first).
With ``raw_frame`` each state also goes out as one message (``limen.rosio.raw_frame``, for
``phi -p input:=frame``). With ``observe:=robot`` a state goes out as what the robot's
drivers publish instead: the task's sensors, read by its sensor model (the same draws as
``limen.jobs.rollout`` for the seed), as standard messages on ``<message>_topic``
(``limen.rosio.robot_bags``); the bag then holds those and the privileged state apart. At the end: the final state, then the outcome on ``/limen/status/sim`` and, with
``out``, ``<out>/episode-<seed>.json`` and a bag of the episode (obs as φ published them,
reward from ``interface`` if given, else 0).
"""

from __future__ import annotations

import importlib
import json
import time
from pathlib import Path

import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float32MultiArray, Float64MultiArray, String

from limen_ros._common import STATUS, STREAM_QOS, to_msg

RESULT_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _percentiles(seconds: list) -> dict:
    if not seconds:
        return {}
    ms = np.asarray(seconds) * 1e3
    return {"p50": round(float(np.median(ms)), 2), "p99": round(float(np.percentile(ms, 99)), 2),
            "max": round(float(ms.max()), 2)}


class ExternalControl:
    def __init__(self, node, p: dict):
        import jax
        jax.config.update("jax_platforms", "cpu")

        from limen.rosio.bags import Encoder, task_raw_fields, topic
        from limen.jobs.rollout import Episode
        from limen.core.task import load_task

        if not p["task"]:
            raise SystemExit("sim: control:=external needs -p task:=NAME")
        self.node, self.p = node, p
        self.task = task = load_task(p["task"], p["observe"])
        self.episode = Episode(task, p["seed"], p["steps"] or None)
        self.encoder = Encoder(task.name, task_raw_fields(task).keys())
        self.start_ns = time.time_ns()
        self.robot = None
        if task.observe == "robot":  # the robot's messages: limen.rosio.robot_bags
            from limen.rosio.robot_bags import RobotEncoder, robot_topic
            from limen.jobs.rollout import Sensing
            self.robot = RobotEncoder(task, list(task_raw_fields(task)), self.start_ns)
            self.sensing, self.readings = Sensing(task, self.episode.start), {}
            self.robot_topics = {
                robot_topic(task.name, m): node.declare_parameter(
                    f"{m}_topic", robot_topic(task.name, m)).value
                for m in self.robot.messages.names}
        self.frame = None  # raw_frame:=true: each state also as one message (limen.rosio.raw_frame)
        if p["raw_frame"]:
            from limen.rosio import raw_frame
            from limen.robot.phi import FrameLayout
            self.frame = (raw_frame, FrameLayout(task_raw_fields(task)), node.create_publisher(
                Float64MultiArray, topic(task.name, raw_frame.TOPIC), STREAM_QOS))
        self.dt_ns = round(task.constants.get("CTRL_DT", 0.05) * 1e9)
        self.actions: dict = {}  # stamp (or None) -> action values
        self.obs: dict = {}  # stamp -> φ as published
        self.applied, self.missed, self.resent = [], 0, 0
        self.round_trip: list = []  # state first published -> its action received (late too), s
        self.published: dict = {}  # stamp -> when its state first went out
        self.last_action = None
        self.pubs: dict = {}
        self.pub_result = node.create_publisher(String, STATUS + "/sim", RESULT_QOS)
        node.create_subscription(Float32MultiArray, p["action_topic"] or topic(task.name, "phi_action"),
                                 self._on_action, STREAM_QOS, raw=True)
        node.create_subscription(Float32MultiArray, topic(task.name, "obs"), self._on_obs,
                                 STREAM_QOS, raw=True)
        self.stamp = self._stamp(0)
        self._publish(self.episode.raw, self.stamp)
        self.sent_at = time.monotonic()
        node.create_timer(p["resend_s"], self._resend)
        node.get_logger().info(f"external control of {task.name} (seed {p['seed']}, "
                               f"{'lockstep' if p['rate'] <= 0 else str(p['rate']) + ' Hz'})")

    def _stamp(self, t: int) -> int:
        return self.start_ns + t * self.dt_ns

    def _publish(self, raw: dict, stamp: int) -> None:
        from limen.rosio.bags import Trajectory

        self.published.setdefault(stamp, time.monotonic())
        if self.robot is not None:
            if stamp not in self.readings:  # read once: a re-send repeats the same readings
                state = self.task.state_from_raw(raw)
                self.readings[stamp] = self.sensing.read(state).sensors
            messages = [(self.robot_topics[tp], t, d)
                        for tp, t, d in self.robot.sensors(self.readings[stamp], stamp)]
        else:
            one = Trajectory({k: np.asarray(v)[None] for k, v in raw.items()},
                             np.zeros((0, 1), np.float32), np.zeros(0), np.zeros(0), False)
            messages = self.encoder.step(one, 0, stamp, stamped=True)
        for tp, msgtype, data in messages:
            if tp not in self.pubs:
                pkg, _, name = msgtype.split("/")
                cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
                self.pubs[tp] = self.node.create_publisher(cls, tp, STREAM_QOS)
            self.pubs[tp].publish(data)
        if self.frame is not None:
            module, layout, pub = self.frame
            pub.publish(module.encode(layout, raw, stamp))

    def _on_obs(self, data: bytes):
        from limen.rosio import cdr_decode

        try:
            values, stamp = cdr_decode.multiarray(data, "f")
        except ValueError:
            return
        if stamp is not None:
            self.obs[stamp] = values.copy()

    def _on_action(self, data: bytes):
        from limen.rosio import cdr_decode

        try:
            values, stamp = cdr_decode.multiarray(data, "f")
        except ValueError as e:
            self.node.get_logger().warning(f"dropped an action: {e}", throttle_duration_sec=2.0)
            return
        self.actions[stamp] = values.copy()
        if stamp in self.published and stamp != self.start_ns:  # step 0 waits on discovery
            self.round_trip.append(time.monotonic() - self.published.pop(stamp))
        first = not self.episode.actions
        if (self.p["rate"] <= 0 or first) and (stamp == self.stamp or stamp is None):
            self._advance(self.actions.pop(stamp))
            if self.p["rate"] > 0 and first:  # the control clock starts with the first action
                self.node.create_timer(1.0 / self.p["rate"], self._tick)

    def _tick(self):
        if self.episode.done:
            return
        action = self.actions.pop(self.stamp, None)
        if action is None:
            action = self.actions.pop(None, None)
        if action is None:
            self.missed += 1
            action = self.last_action if self.last_action is not None else self._zero()
        self._advance(action)

    def _zero(self):
        return np.zeros(() if self.task.discrete else (self.task.action_dim,), np.float32)

    def _resend(self):
        if self.p["rate"] > 0 and self.episode.actions:
            return  # on the clock: a late action is a missed step, not a re-send
        if not self.episode.done and time.monotonic() - self.sent_at > self.p["resend_s"]:
            self.resent += 1
            self._publish(self.episode.raw, self.stamp)
            self.sent_at = time.monotonic()

    def _advance(self, action):
        if self.episode.done:
            return
        try:
            a, nxt = self.episode.step(action)
        except ValueError as e:  # a malformed action: the robot holds still, counted
            self.node.get_logger().warning(f"action refused: {e}", throttle_duration_sec=2.0)
            return
        self.last_action = action
        self.applied.append(self.stamp)
        self.actions = {s: v for s, v in self.actions.items() if s is None or s > self.stamp}
        self.stamp = self._stamp(len(self.episode.actions))
        self._publish(nxt, self.stamp)  # the final state too: T+1 raw states
        self.sent_at = time.monotonic()
        if self.episode.done:  # φ's last obs may still be on its way (another topic)
            deadline = time.monotonic() + 2.0
            self.finish_timer = self.node.create_timer(0.05, lambda: self._finish(deadline))

    def _finish(self, deadline: float):
        if time.monotonic() < deadline and not all(s in self.obs for s in self.applied):
            return
        self.finish_timer.cancel()
        raw, action, metric = self.episode.outcome()
        result = {"type": "episode", "task": self.task.name, "seed": self.p["seed"],
                  "steps": len(action), "success": bool(metric["success"]),
                  "metric": {k: (v.item() if hasattr(v, "item") else v) for k, v in metric.items()},
                  "missed": self.missed, "resent": self.resent,
                  "obs_received": sum(s in self.obs for s in self.applied),
                  "round_trip_ms": _percentiles(self.round_trip)}
        if self.p["out"]:
            result["bag"] = self._write(raw, action, metric)
            out = Path(self.p["out"]) / f"episode-{self.p['seed']}.json"
            out.write_text(json.dumps({**result, "action": action.tolist()}))
        self.pub_result.publish(to_msg(result))
        self.node.get_logger().info(f"episode over: {json.dumps(result)}")
        self.node.create_timer(1.0, self._exit)  # let reliable delivery finish

    def _exit(self):
        self.node.done = True

    def _write(self, raw, action, metric) -> str:
        """The episode as a LIMEN bag: obs as φ published them (zeros where none came)."""
        from limen.rosio.bags import Trajectory, write_bag

        dim = len(next(iter(self.obs.values()))) if self.obs else 1
        obs = np.stack([self.obs.get(s, np.zeros(dim, np.float32)) for s in self.applied])
        reward = self._rewards(raw, action)
        path = Path(self.p["out"]) / f"episode-{self.p['seed']}"
        traj = Trajectory(raw, obs.astype(np.float32), action, reward, bool(metric["success"]),
                          {"candidate": "external", "seed": str(self.p["seed"])},
                          sensed=self.sensing.stacked() if self.robot is not None else None)
        write_bag(path, traj, self.task.name, dt=self.dt_ns / 1e9, start_ns=self.start_ns)
        return str(path)

    def _rewards(self, raw, action) -> np.ndarray:
        if not self.p["interface"]:
            return np.zeros(len(action), np.float32)
        from limen.safety.program import Interface
        from limen.jobs.rollout import interface_functions

        _, reward = interface_functions(self.task, Interface.from_text(
            Path(self.p["interface"]).read_text()))
        s = self.task.state_from_raw
        row = lambda t: {k: v[t] for k, v in raw.items()}  # noqa: E731
        return np.asarray([float(reward(s(row(t)), action[t], s(row(t + 1))))
                           for t in range(len(action))], np.float32)
