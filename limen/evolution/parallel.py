"""Evaluate several candidates at once on one machine: K sandboxed workers per GPU
(pinned with ``CUDA_VISIBLE_DEVICES``; while one compiles on the CPU another trains), or
several CPU workers.

The loop is the one several ROS ``sim`` nodes give (asynchronous MAP-Elites): whenever a
worker is free, a candidate is proposed from the archive as it stands and sent to it;
results are told back in the order they finish, to the same
:class:`limen.evolution.evolve.Evolution` as ``limen evolve`` (its ``ask``/``tell``), so run
directory, resume and stop rules are unchanged. Only the worker threads wait on training
(``Evolution.evaluate``); asking and telling stay on the calling thread. Parallel runs
are not replayable candidate for candidate: which parents exist when a candidate is
proposed depends on timing.
"""

from __future__ import annotations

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
    """Evaluate ``evo``'s candidates on its settings' workers, as many at once as there are
    workers; the best record."""
    s = evo.s
    envs = worker_envs(s.devices, s.workers, evo.workers_per_device())
    workers = [evo.new_worker(env) for env in envs]
    for w in workers:
        w.start()  # each warms up while the first candidates are proposed
    evo.resume()
    free = list(workers)
    running = {}  # future -> (candidate, worker)
    try:
        with ThreadPoolExecutor(len(workers)) as pool:

            def submit(candidate, worker):
                running[pool.submit(evo.evaluate, candidate, worker)] = (candidate, worker)

            while True:
                while free and (candidate := evo.ask()) is not None:
                    if not candidate.finished:  # else a failure, stored already
                        submit(candidate, free.pop())
                if not running:
                    break
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in finished:
                    candidate, worker = running.pop(future)
                    label = worker_label(envs, workers.index(worker))
                    candidate = evo.tell(candidate, future.result(), worker=label)
                    if not candidate.finished:  # its 2x: on the worker that trained its 1x
                        submit(candidate, worker)
                        continue
                    worker.start()  # one that was stopped warms up again meanwhile
                    free.append(worker)
    finally:
        for w in workers:
            w.close()
        evo.worker.close()
    return evo.best()
