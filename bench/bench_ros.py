"""ROS 2 bridge figures: phi latency (raw state in -> observation out, across processes,
p50/p99), the highest frame rate phi sustains without drops, bag write/read throughput.

    python bench/bench_ros.py [--frames 300] [--seconds 2]
    python bench/bench_ros.py --bags-only     # bag figures alone, no ROS build

Builds ros_ws with colcon into a temp dir and starts ``phi`` as ``ros2 run`` would.
"""

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from ros_nodes import Nodes, build_workspace  # noqa: E402

TASK, TOPIC = "gridworld-easy", "/limen/gridworld_easy"


def interface_file(task, path: Path) -> Path:
    from limen.program import Interface, combine, constants_preamble

    text = combine(Interface(task.default_observation, task.default_reward), "bench")
    cut = text.index("\n\n") + 2
    path.write_text(text[:cut] + constants_preamble(text, task.constants) + text[cut:])
    return path


def bag_throughput(task, base: Path, steps: int) -> dict:
    import jax

    from limen.bags import Trajectory, read_bag, write_bag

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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--rates", default="50,100,200,400,800")
    ap.add_argument("--bag-steps", type=int, default=2000)
    ap.add_argument("--bags-only", action="store_true", help="only the bag write/read figures")
    args = ap.parse_args()
    if args.bags_only:
        from limen.task import load_task

        base = Path(tempfile.mkdtemp(prefix="limen-bench-bags-"))
        bags = bag_throughput(load_task(TASK), base, args.bag_steps)
        print(json.dumps({"machine": machine(), "bag": bags}, indent=2))
        return

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float32MultiArray, Int32MultiArray

    from limen.task import load_task

    task = load_task(TASK)
    base = Path(tempfile.mkdtemp(prefix="limen-bench-ros-"))
    results = {"machine": machine(), "bag": bag_throughput(task, base, args.bag_steps)}
    env = build_workspace(base)
    domain = 90
    nodes = Nodes(env, domain, base)
    rclpy.init(domain_id=domain)
    node = rclpy.create_node("limen_bench")
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    got = []
    node.create_subscription(Float32MultiArray, f"{TOPIC}/obs",
                             lambda m: got.append(time.perf_counter()), qos)
    import jax
    raw = {k: np.ravel(v).astype(int).tolist()
           for k, v in task.raw_from_state(task.reset(jax.random.key(0))).items()}
    pubs = {k: node.create_publisher(Int32MultiArray, f"{TOPIC}/raw/{k}", qos) for k in raw}
    msgs = {k: Int32MultiArray(data=v) for k, v in raw.items()}
    try:
        nodes.start("phi", "phi", task=TASK, interface=str(interface_file(task, base / "i.py")))
        nodes.wait_log("phi", "raw fields", 180)

        def spin(seconds):
            end = time.perf_counter() + seconds
            while time.perf_counter() < end:
                rclpy.spin_once(node, timeout_sec=0.001)

        def frame():
            for k, p in pubs.items():
                p.publish(msgs[k])
            return time.perf_counter()

        deadline = time.monotonic() + 30  # discovery and φ's first compile
        while not got and time.monotonic() < deadline:
            frame()
            spin(0.2)
        spin(1.0)
        lat = []
        for _ in range(args.frames):  # one frame at a time: latency
            n = len(got)
            sent = frame()
            end = time.perf_counter() + 1.0
            while len(got) == n and time.perf_counter() < end:
                rclpy.spin_once(node, timeout_sec=0.0005)
            if len(got) > n:
                lat.append(got[-1] - sent)
        lat_ms = np.array(lat) * 1e3
        results["phi_latency_ms"] = {"p50": float(np.percentile(lat_ms, 50)),
                                     "p99": float(np.percentile(lat_ms, 99)),
                                     "frames": len(lat), "lost": args.frames - len(lat)}
        rates = {}
        for rate in [float(r) for r in args.rates.split(",")]:
            spin(0.5)
            n0, count = len(got), int(rate * args.seconds)
            t0 = time.perf_counter()
            for i in range(count):
                frame()
                while time.perf_counter() < t0 + (i + 1) / rate:
                    rclpy.spin_once(node, timeout_sec=0)
            spin(1.5)
            rates[rate] = {"sent": count, "received": len(got) - n0}
        results["phi_rates_frames_per_s"] = rates
        ok = [r for r, v in rates.items() if v["received"] == v["sent"]]
        results["phi_max_rate_without_drops"] = max(ok) if ok else None
    finally:
        nodes.close()
        node.destroy_node()
        rclpy.shutdown()
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
