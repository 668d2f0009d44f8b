"""Robot-side φ per frame, in one process (no ROS transport): the jitted φ as `limen score`
calls it, φ compiled ahead of time on the frame's per-dtype buffers (`FramePhi`, what
`phi` runs), and the default Go1 φ run as NumPy (trusted code only: the task's own
default; the node never runs interfaces this way); then the per-message costs: rclpy's
message objects against `limen.rosio.cdr_decode`, and the frame assembler.

    python bench/bench_phi.py [--calls 3000]
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ros import interface_file, machine  # noqa: E402


def timed(fn, calls: int) -> dict:
    for _ in range(200):
        fn()
    ts = []
    for _ in range(calls):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    us = np.array(ts) * 1e6
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99))}


def numpy_go1(task, text: str):
    ns = {"jnp": np, **{k: np.asarray(v) for k, v in task.constants.items()}}
    exec(text.split("# ---- reward program")[0].replace("import jax.numpy as jnp", ""), ns)
    return lambda raw: np.asarray(ns["get_observation"](task.state_from_raw(raw)), np.float32)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=3000)
    args = ap.parse_args()
    import tempfile

    import jax
    jax.config.update("jax_platforms", "cpu")
    from limen.rosio.bags import task_raw_fields
    from limen.robot.phi import FrameAssembler, FramePhi, load_interface
    from limen.core.task import load_task
    from limen.training import cpu_linalg

    cpu_linalg.install()  # before this process's JAX work (limen/training/cpu_linalg.py)
    out = {"machine": machine(), "load_at_start": os.getloadavg()[0]}
    base = Path(tempfile.mkdtemp(prefix="limen-bench-phi-"))
    for name in ("go1-push", "gridworld-easy"):
        task = load_task(name)
        fields = task_raw_fields(task)
        raw = {k: np.asarray(v).astype(fields[k][1])
               for k, v in task.raw_from_state(task.reset(jax.random.key(0))).items()}
        path = interface_file(task, base / f"{name}.py")
        observe = load_interface(path, task)[0]
        phi = FramePhi(path, task)
        bufs = phi.layout.pack(raw)
        res = {"jit_per_call": timed(lambda: observe(raw), args.calls),
               "aot_frame_buffers": timed(lambda: phi(bufs), args.calls)}
        assert np.array_equal(phi(bufs), observe(raw))
        if name == "go1-push":
            np_phi = numpy_go1(task, path.read_text())
            assert np.allclose(np_phi(raw), observe(raw), atol=1e-6)
            res["numpy"] = timed(lambda: np_phi(raw), args.calls)
        asm, names, stamp = FrameAssembler(fields), list(fields), [0]

        def frame():
            stamp[0] += 1
            for k in names:
                asm.add(k, raw[k], 0.0, stamp[0])
        res["assemble_frame"] = timed(frame, args.calls // 4)
        out[name] = res
    out["decode_one_message"] = decode_costs(args.calls)
    print(json.dumps(out, indent=2))


def decode_costs(calls: int) -> dict:
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from limen.rosio import cdr_decode
    from limen.rosio.stamps import stamp_label

    m = Float64MultiArray(data=list(np.arange(12.0)))
    m.layout.dim = [MultiArrayDimension(label="ctrl", size=12, stride=12),
                    MultiArrayDimension(label=stamp_label(123), size=1, stride=1)]
    b = serialize_message(m)
    return {"rclpy_message_object": timed(lambda: deserialize_message(b, Float64MultiArray), calls),
            "cdr_decode": timed(lambda: cdr_decode.multiarray(b, "d"), calls)}


if __name__ == "__main__":
    main()
