"""ROS 2 bridge figures: phi latency (raw state in -> observation out, across processes,
p50/p99 per offered frame rate), drops at each rate up to 1 kHz, on the Go1 state (15
messages a frame) and a gridworld state; bag write/read throughput.

    python bench/bench_ros.py [--tasks go1-push,gridworld-easy] [--seconds 3] [--frames 300]
    python bench/bench_ros.py --bags-only        # bag write/read alone (first, second bag)

Builds ros_ws with colcon into a temp dir and starts ``phi`` as ``ros2 run`` would. Raw
messages carry their step stamp (``limen.robot.phi``); every observation is matched to its
frame by that stamp, so latency is measured at every rate, 1 kHz included.
"""

import argparse
import json
import os
import platform
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from ros_nodes import Nodes, build_workspace  # noqa: E402

def interface_file(task, path: Path) -> Path:
    from limen.safety.program import Interface, exported

    path.write_text(exported(Interface(task.default_observation, task.default_reward), "bench",
                             task.constants))
    return path


def bag_throughput(task, base: Path, steps: int) -> dict:
    import jax

    from limen.rosio.bags import Trajectory, read_bag, write_bag

    raw1 = task.raw_from_state(task.reset(jax.random.key(0)))
    raw = {k: np.repeat(v[None], steps, 0) for k, v in raw1.items()}
    traj = Trajectory(raw, np.zeros((steps, 98), np.float32), np.zeros(steps, np.int32),
                      np.zeros(steps, np.float32), False, {"candidate": "bench"})
    per_step = len(raw) + 3
    writes = []  # the first bag of the process pays for imports and type setup
    for i in range(2):
        t0 = time.perf_counter()
        write_bag(base / f"bench_bag{i}", traj, task.name)
        writes.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    back = read_bag(base / "bench_bag0")
    r = time.perf_counter() - t0
    assert back.steps == steps
    n = steps * per_step
    return {"messages": n, "write_msg_per_s": n / writes[0],
            "write_msg_per_s_second_bag": n / writes[1], "read_decode_msg_per_s": n / r}


def machine() -> str:
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo")
                if line.startswith("model name")), platform.processor())
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def cpu_s(pid: int, thread: int | None = None) -> float:
    """User + system CPU seconds of a process so far (all its threads: DDS's too), or of
    one of its threads."""
    path = f"/proc/{pid}/task/{thread}/stat" if thread else f"/proc/{pid}/stat"
    fields = open(path).read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def frame_message(task):
    """The task's first raw state as one raw_frame message (limen.rosio.raw_frame)."""
    import jax
    from std_msgs.msg import Float64MultiArray

    from limen.rosio import raw_frame
    from limen.rosio.bags import task_raw_fields, topic
    from limen.robot.phi import FrameLayout

    layout = FrameLayout(task_raw_fields(task))
    raw = task.raw_from_state(task.reset(jax.random.key(0)))
    b = bytearray(raw_frame.encode(layout, raw, 0))
    at = raw_frame.FrameReader(layout).at

    def patch(b, ns):
        b[at:at + 19] = f"{ns:019d}".encode()
    return [(topic(task.name, raw_frame.TOPIC), Float64MultiArray, b, patch)]


def raw_messages(task):
    """The task's first raw state as stamped CDR messages (topic, type, bytes) and, per
    message, a function that patches a new stamp into the bytes."""
    import jax
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, Int32MultiArray, MultiArrayDimension

    from limen.rosio.bags import JOINT_FIELDS, raw_field_topic, task_raw_fields
    from limen.rosio.stamps import stamp_label

    fields = task_raw_fields(task)
    raw = {k: np.asarray(v) for k, v in task.raw_from_state(task.reset(jax.random.key(0))).items()}
    out = []
    if "qpos" in fields:
        m = JointState(position=raw["qpos"].astype(float).tolist(),
                       velocity=raw["qvel"].astype(float).tolist())
        m.name = [f"q{i}" for i in range(len(m.position))]

        def joints(b, ns):  # header.stamp: int32 sec, uint32 nanosec after the CDR header
            b[4:12] = np.array([ns // 10**9, ns % 10**9], "<u4").tobytes()
        out.append((raw_field_topic(task.name, "qpos"), JointState,
                    bytearray(serialize_message(m)), joints))
    for name, (shape, dtype) in fields.items():
        if name in JOINT_FIELDS:
            continue
        cls = Float64MultiArray if dtype.kind == "f" else Int32MultiArray
        m = cls(data=raw[name].reshape(-1).tolist())
        m.layout.dim = [MultiArrayDimension(label=name, size=int(np.prod(shape)), stride=1),
                        MultiArrayDimension(label=stamp_label(0), size=1, stride=1)]
        b = bytearray(serialize_message(m))
        at = b.find(stamp_label(0).encode())

        def patch(b, ns, at=at):
            b[at:at + 25] = stamp_label(ns).encode()
        out.append((raw_field_topic(task.name, name), cls, b, patch))
    return out


def robot_messages(task):
    """(topic, class, CDR bytes, stamp patch) per message of a robot-mode frame: the task's
    sensors at its reset state as its robot's driver publishes them (robot mode)."""
    import importlib

    import jax

    from limen.rosio.robot_bags import robot_topic, sensor_messages
    from limen.rosio.sensor_msgs import full_type

    messages = sensor_messages(task)
    readings = {n: np.asarray(v) for n, v in
                task.sense(task.reset(jax.random.key(0))).sensors.items()}
    out = []
    for name, ros_type, data in messages.encode(readings, 0):
        pkg, _, cls = full_type(ros_type).split("/")

        def patch(b, ns):  # header.stamp: int32 sec, uint32 nanosec after the CDR header
            b[4:12] = np.array([ns // 10**9, ns % 10**9], "<u4").tobytes()
        out.append((robot_topic(task.name, name),
                    getattr(importlib.import_module(f"{pkg}.msg"), cls), bytearray(data), patch))
    return out


def phi_figures(task, base, nodes, frames, seconds, rates, policy=None, packed=False,
                rt_priority=0):
    """Start phi on the task's default interface; offer frames one at a time (latency
    at rest), then at each rate; every observation is matched to its frame's stamp.
    With ``policy`` (a policy folder) the latency is to phi's action (``phi_action``)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float32MultiArray, String

    from limen.rosio.bags import topic
    from limen.rosio.stamps import stamp_of

    label = task.name.replace("-", "_")
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node = rclpy.create_node(f"limen_bench_{label}")
    sent, got, status = {}, {}, []

    def on_obs(m):
        got[stamp_of([m.layout.dim[-1].label])] = time.perf_counter()
    out = "obs" if policy is None else "phi_action"
    node.create_subscription(Float32MultiArray, topic(task.name, out), on_obs, qos)
    node.create_subscription(String, "/limen/status/phi", lambda m: status.append(m.data), 10)
    robot = task.observe == "robot"
    msgs = (robot_messages(task) if robot else frame_message(task) if packed
            else raw_messages(task))
    pubs = [node.create_publisher(cls, tp, qos) for tp, cls, _, _ in msgs]
    ex = EventsExecutor()  # spun here, one thread: publishing from a second deadlocks it
    ex.add_node(node)
    stamp = [1_000_000_000]

    def frame():
        stamp[0] += 1000  # a new step
        for pub, (_, _, b, patch) in zip(pubs, msgs):
            patch(b, stamp[0])
            pub.publish(bytes(b))
        sent[stamp[0]] = time.perf_counter()
        return stamp[0]

    def wait(cond, timeout):
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.001)
        return cond()

    def summary(stamps):
        lat = np.array([got[s] - sent[s] for s in stamps if s in got]) * 1e3
        out = {"sent": len(stamps), "received": len(lat), "dropped": len(stamps) - len(lat)}
        if len(lat):
            out.update(p50_ms=float(np.percentile(lat, 50)), p99_ms=float(np.percentile(lat, 99)),
                       max_ms=float(lat.max()))
        return out

    try:
        iface = interface_file(task, base / f"{label}.py")
        extra = {"policy": policy} if policy else {}
        if packed:
            extra["input"] = "frame"
        if rt_priority:
            extra["rt_priority"] = rt_priority
        if robot:
            extra["observe"] = "robot"
        phi = nodes.start(f"phi_{label}", "phi", task=task.name, interface=str(iface), **extra)
        nodes.wait_log(f"phi_{label}", "raw fields", 300)
        deadline = time.monotonic() + 60  # discovery
        while not wait(lambda: got, 0.2) and time.monotonic() < deadline:
            frame()
        assert got, "phi never answered"
        wait(lambda: False, 1.0)
        rest = []
        for _ in range(frames):  # one frame at a time
            s = frame()
            wait(lambda: s in got, 1.0)
            rest.append(s)
        results = {"at_rest": summary(rest), "rates": {}}
        for rate in rates:
            wait(lambda: False, 0.5)
            count, t0, stamps = int(rate * seconds), time.perf_counter(), []
            cpu0, own0, main0 = cpu_s(phi.pid), cpu_s(os.getpid()), cpu_s(phi.pid, phi.pid)
            for i in range(count):
                stamps.append(frame())
                while (pause := t0 + (i + 1) / rate - time.perf_counter()) > 0:
                    ex.spin_once(timeout_sec=pause)
            offered = count / (time.perf_counter() - t0)
            wait(lambda: all(s in got for s in stamps), 3.0)
            cpu = (cpu_s(phi.pid) - cpu0, cpu_s(os.getpid()) - own0,
                   cpu_s(phi.pid, phi.pid) - main0)
            results["rates"][str(int(rate))] = {
                **summary(stamps), "offered_per_s": offered,
                "phi_cpu_us_per_frame": cpu[0] / count * 1e6,
                "phi_python_thread_cpu_us_per_frame": cpu[2] / count * 1e6,
                "bench_cpu_us_per_frame": cpu[1] / count * 1e6}
        wait(lambda: status, 2.0)
        results["phi_counts"] = json.loads(status[-1]) if status else None
        return results
    finally:
        ex.shutdown()
        node.destroy_node()
        if f"phi_{label}" in nodes.procs:  # the next run starts its own
            nodes.kill(f"phi_{label}", signal.SIGTERM)
            del nodes.procs[f"phi_{label}"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", default="go1-push,gridworld-easy")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--rates", default="200,500,1000")
    ap.add_argument("--bag-steps", type=int, default=2000)
    ap.add_argument("--bags-only", action="store_true", help="the bag figures alone, no ROS build")
    ap.add_argument("--policy", default="", help="a Go1 policy folder: also measure raw state "
                    "-> phi's action (e.g. bags/go1-push-c0000/policy)")
    ap.add_argument("--rt-priority", type=int, default=0, help="with --frame: again with "
                    "phi's callbacks on SCHED_FIFO at this priority (needs CAP_SYS_NICE)")
    ap.add_argument("--frame", action="store_true", help="also Go1 as one raw_frame message "
                    "a step (limen.rosio.raw_frame, phi -p input:=frame)")
    ap.add_argument("--robot", action="store_true", help="also Go1 in robot mode: its "
                    "driver's 3 standard messages a step (phi -p observe:=robot)")
    args = ap.parse_args()

    import rclpy

    from limen.core.task import load_task
    from limen.training import cpu_linalg

    cpu_linalg.install()  # before this process's JAX work (limen/training/cpu_linalg.py)
    results = {"machine": machine(), "load_at_start": os.getloadavg()[0]}
    base = Path(tempfile.mkdtemp(prefix="limen-bench-ros-"))
    results["bag"] = bag_throughput(load_task("gridworld-easy"), base, args.bag_steps)
    if args.bags_only:
        print(json.dumps(results, indent=2))
        return
    env = build_workspace(base)
    domain = 90
    nodes = Nodes(env, domain, base)
    rclpy.init(domain_id=domain)
    try:
        for name in filter(None, args.tasks.split(",")):
            results[f"phi_{name}"] = phi_figures(
                load_task(name), base, nodes, args.frames, args.seconds,
                [float(r) for r in args.rates.split(",")])
        if args.frame:
            results["phi_go1-push_raw_frame"] = phi_figures(
                load_task("go1-push"), base, nodes, args.frames, args.seconds,
                [float(r) for r in args.rates.split(",")], packed=True)
            if args.rt_priority:
                results["phi_go1-push_raw_frame_rt"] = phi_figures(
                    load_task("go1-push"), base, nodes, args.frames, args.seconds,
                    [float(r) for r in args.rates.split(",")], packed=True,
                    rt_priority=args.rt_priority)
        if args.robot:
            results["phi_go1-push_robot"] = phi_figures(
                load_task("go1-push", "robot"), base, nodes, args.frames, args.seconds,
                [float(r) for r in args.rates.split(",")])
        if args.policy:
            results["go1_action"] = phi_figures(
                load_task("go1-push"), base, nodes, args.frames, args.seconds,
                [float(r) for r in args.rates.split(",")], str(Path(args.policy).resolve()))
    finally:
        nodes.close()
        rclpy.shutdown()
    for key in [k for k in results if k.startswith("phi_go1-push")]:
        go1 = results[key].get("rates", {}).get("1000")
        if go1:
            results[f"target_1khz_{key}"] = {
                "p99_ms": go1.get("p99_ms"), "dropped": go1["dropped"],
                "met": go1["dropped"] == 0 and go1.get("p99_ms", 9) < 1.0}
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
