"""Evaluate several candidates at once on one machine: K sandboxed workers per GPU
(pinned with ``CUDA_VISIBLE_DEVICES``; while one compiles on the CPU another trains), or
several CPU workers.

The loop is the one several ROS ``sim`` nodes give (asynchronous MAP-Elites): whenever a
worker is free, a candidate is proposed from the archive as it stands and sent to it;
results are stored and inserted in the order they finish, by the same
:class:`limen.evolution.evolve.Evolution` as ``limen evolve``, so run directory, resume and stop
rules are unchanged. Only the worker threads wait on training; proposing, storing and
inserting stay on the calling thread. Parallel runs are not replayable candidate for
candidate: which parents exist when a candidate is proposed depends on timing.
"""

from __future__ import annotations

import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait


def worker_envs(devices: list[str] | None, workers: int, per_device: int = 1) -> list[dict]:
    """One environment per worker: ``per_device`` workers on each GPU of ``devices``, else
    ``workers`` CPU ones. Workers sharing a GPU allocate as they go, each within its share
    of the card's memory, so one compiles while another trains."""
    if not devices:
        return [{} for _ in range(max(1, workers))]
    per_device = max(1, per_device)
    share = {} if per_device == 1 else {
        "XLA_PYTHON_CLIENT_PREALLOCATE": "false",
        "XLA_PYTHON_CLIENT_MEM_FRACTION": f"{0.9 / per_device:.3f}"}
    return [{"CUDA_VISIBLE_DEVICES": str(d), **share} for d in devices
            for _ in range(per_device)]


def worker_label(envs: list[dict], i: int):
    """How a record names the worker that evaluated it: its GPU (and slot on it), or index."""
    gpu = envs[i].get("CUDA_VISIBLE_DEVICES")
    if gpu is None:
        return i
    return {"CUDA_VISIBLE_DEVICES": gpu,
            "slot": sum(e.get("CUDA_VISIBLE_DEVICES") == gpu for e in envs[:i])}


def run_parallel(evo) -> dict | None:
    s = evo.s
    envs = worker_envs(s.devices, s.workers, evo.workers_per_device())
    workers = [evo.new_worker(env) for env in envs]
    for w in workers:
        w.start()  # each warms up while the first candidates are proposed
    todo = evo.resume()
    free = list(workers)
    running = {}  # future -> (record, worker, t0)
    try:
        with ThreadPoolExecutor(len(workers)) as pool:
            while todo or running:
                while todo and free:
                    if evo.should_stop():
                        evo.emit("stop", reason=evo.stopped, cost=evo.cost())
                        todo = []
                        break
                    iteration = todo.pop(0)
                    t0 = time.time()
                    record, failed = evo.propose(iteration)
                    if failed is not None:
                        evo._finish(record, failed)
                        continue
                    evo.emit("start", id=record["id"], iteration=iteration,
                             parent=record["parent"], note=record["note"])
                    rejected = evo.prepare(record)  # parsing stays on this thread
                    if rejected is not None:
                        rejected["seconds"] = time.time() - t0
                        evo._finish(record, rejected)
                        continue
                    worker = free.pop()
                    running[pool.submit(evo._run, record, worker)] = (record, worker, t0)
                if not running:
                    continue
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in finished:
                    record, worker, t0 = running.pop(future)
                    result = future.result()
                    result["seconds"] = time.time() - t0
                    result["worker"] = worker_label(envs, workers.index(worker))
                    evo._finish(record, result)
                    worker.start()  # one that was stopped warms up again meanwhile
                    free.append(worker)
    finally:
        for w in workers:
            w.close()
        evo.worker.close()
    return evo.best()
