"""Sharing candidate evaluations among several workers: the protocol, without any transport.

The dispatcher (the evolution side) offers jobs; workers (``sim`` nodes) claim one
at a time; the dispatcher grants each job to its first claimant, reassigns a job
whose holder stops heartbeating, and keeps the first result per job, ignoring the
rest. Messages are plain dicts (the ROS nodes send them as JSON), so all of the
state machine, its timeouts and the dedupe are tested here without ROS.

    dispatcher -> workers   {"type": "offer", "job": id, "payload": {...}}
                            {"type": "grant", "job": id, "node": name}
                            {"type": "revoke", "job": id, "node": name}  (holder went silent)
                            {"type": "done", "job": id}             (answer to a late claim)
    workers -> dispatcher   {"type": "claim", "job": id, "node": name}
                            {"type": "heartbeat", "job": id, "node": name}
                            {"type": "result", "job": id, "node": name, "result": {...}}

Trust: a claimant's identity is the ``node`` name its messages carry (a sim's ``name``
parameter, ``/i`` per worker slot). The dispatcher binds each grant to that name and
accepts a heartbeat only from the job's holder and a result only from a node the job
was granted to (a revoked holder may still finish it); anything else (a job never
granted, another node's job, a field of the wrong type) is counted in ``forged`` and
dropped. ROS 2 authenticates nothing (grants, with the names, are published for all to
read), so this is a consistency check against mistakes, stale messages and naive
forgeries, not cryptographic trust: anyone on the domain can send a result under the
holder's name. For that, run the domain with SROS 2 (DDS security) access control.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Callable

from limen.core.results import EvalResult

if TYPE_CHECKING:
    from limen.evolution.evolve import Candidate


@dataclass
class Job:
    id: str
    payload: dict
    holder: str | None = None
    last_beat: float = 0.0
    last_offer: float = 0.0
    attempts: int = 0  # grants so far; > 1 means it was reassigned
    done: bool = False
    holders: list = field(default_factory=list)  # every node it was granted to


class Dispatcher:
    """The evolution side. ``clock`` is injectable so tests control time."""

    def __init__(self, timeout_s: float = 10.0, reoffer_s: float = 2.0,
                 clock: Callable[[], float] = time.monotonic):
        self.timeout_s = timeout_s
        self.reoffer_s = reoffer_s
        self.clock = clock
        self.jobs: dict[str, Job] = {}
        self.duplicates = 0  # results for a job already done (ignored)
        self.reassigned = 0
        self.forged = 0  # messages that match no grant (dropped); see the module's doc
        self.last_forged: str | None = None  # why the last one was dropped

    def offer(self, job_id: str, payload: dict) -> dict:
        if job_id in self.jobs:
            raise ValueError(f"job {job_id} was offered already")
        self.jobs[job_id] = Job(job_id, payload, last_offer=self.clock())
        return {"type": "offer", "job": job_id, "payload": payload}

    def open(self) -> list[str]:
        return [j.id for j in self.jobs.values() if not j.done]

    def claim(self, msg: dict) -> dict | None:
        """Every claim is answered: a grant naming the holder (the claimant, if it was
        first), or ``done``; an unknown job (from an older run) gets no answer."""
        if not (isinstance(msg.get("job"), str) and isinstance(msg.get("node"), str)):
            self._forged(msg, "a claim needs a job and a node name")
            return None
        job = self.jobs.get(msg["job"])
        if job is None:
            return None
        if job.done:
            return {"type": "done", "job": job.id}
        if job.holder is not None:
            return {"type": "grant", "job": job.id, "node": job.holder}
        job.holder, job.last_beat = msg["node"], self.clock()
        job.attempts += 1
        job.holders.append(msg["node"])
        return {"type": "grant", "job": job.id, "node": job.holder}

    def _forged(self, msg: dict, why: str) -> None:
        self.forged += 1
        self.last_forged = (f"{msg.get('type')} for {msg.get('job')!r} from "
                            f"{msg.get('node')!r}: {why}")

    def _granted(self, msg: dict) -> Job | None:
        """The job ``msg`` names if it was ever granted to the node ``msg`` names; else
        None, and the message is counted as forged."""
        job_id, node = msg.get("job"), msg.get("node")
        job = self.jobs.get(job_id) if isinstance(job_id, str) else None
        if job is None or not job.holders:
            self._forged(msg, "no such job was granted")
        elif not isinstance(node, str) or node not in job.holders:
            self._forged(msg, f"granted to {', '.join(job.holders)}")
        else:
            return job
        return None

    def heartbeat(self, msg: dict) -> bool:
        """True when it renews the holder's grant. A former holder's beat (revoked, maybe
        still at work) is ignored; one from a node never granted the job is forged."""
        job = self._granted(msg)
        if job is None or job.holder != msg["node"]:
            return False
        job.last_beat = self.clock()
        return True

    def result(self, msg: dict) -> bool:
        """True for the first result of a job from a node it was granted to; False for a
        later one (a duplicate) or a forged one."""
        job = self._granted(msg)
        if job is None:
            return False
        if job.done:
            self.duplicates += 1
            return False
        if not isinstance(msg.get("result"), dict):
            self._forged(msg, "the result is not an object")
            return False
        job.done, job.holder = True, None
        return True

    def tick(self) -> list[dict]:
        """Messages due now: revokes for silent holders and offers to repeat."""
        now, out = self.clock(), []
        for job in self.jobs.values():
            if job.done:
                continue
            if job.holder is not None and now - job.last_beat > self.timeout_s:
                out.append({"type": "revoke", "job": job.id, "node": job.holder})
                job.holder = None
                self.reassigned += 1
                job.last_offer = -float("inf")  # offer again right away
            if job.holder is None and now - job.last_offer >= self.reoffer_s:
                job.last_offer = now
                out.append({"type": "offer", "job": job.id, "payload": job.payload})
        return out


class Claimant:
    """The worker side: at most one job at a time, claimed from the open offers."""

    def __init__(self, node: str):
        self.node = node
        self.offers: dict[str, dict] = {}  # job -> payload, not yet taken by anyone
        self.claiming: str | None = None
        self.busy: str | None = None
        self.finished: set[str] = set()

    def _next_claim(self) -> dict | None:
        if self.busy or self.claiming:
            return None
        for job in self.offers:
            if job not in self.finished:
                self.claiming = job
                return {"type": "claim", "job": job, "node": self.node}
        return None

    def on_offer(self, msg: dict) -> dict | None:
        """Returns a claim to send, if idle."""
        if msg["job"] not in self.finished and msg["job"] != self.busy:
            self.offers[msg["job"]] = msg["payload"]
        return self._next_claim()

    def on_grant(self, msg: dict) -> tuple[dict | None, dict | None]:
        """(job to start as {"job", "payload"}, or None; next claim to send, or None)."""
        job = msg["job"]
        payload = self.offers.pop(job, None)
        if msg["node"] == self.node and self.claiming == job and payload is not None:
            self.claiming, self.busy = None, job
            return {"job": job, "payload": payload}, None
        if self.claiming == job:  # someone else was first
            self.claiming = None
        return None, self._next_claim()

    def on_done(self, msg: dict) -> dict | None:
        """The job was finished elsewhere; returns the next claim, if any."""
        job = msg["job"]
        self.finished.add(job)
        self.offers.pop(job, None)
        if self.claiming == job:
            self.claiming = None
        return self._next_claim()

    def on_claim_lost(self) -> dict | None:
        """A claim got no grant in time (lost message, dispatcher restarted): try again."""
        self.claiming = None
        return self._next_claim()

    def finish(self, job: str) -> dict | None:
        """The job is done here (its result was sent); returns the next claim, if any."""
        self.finished.add(job)
        self.offers.pop(job, None)
        if self.busy == job:
            self.busy = None
        return self._next_claim()


class DistributedEvolution:
    """Drives :class:`limen.evolution.evolve.Evolution` through a :class:`Dispatcher`.

    A scheduler over the same ``ask``/``tell`` as ``limen evolve``, so the run directory
    and archive are identical; a candidate's job goes out as an offer, and its result
    comes back from the sim that claimed it. Up to ``parallel`` jobs are out at once
    (each candidate proposed from the archive as it stands then: asynchronous
    MAP-Elites). When all are done, one rollout job of the best candidate is offered, if
    ``rollout`` is set. With --fitness robust the sim goes on to 2x in the same job where
    the learning rate is constant; else ``tell`` gives an entrant's 2x training back as a
    second job, offered as ``<id>-2x``, and the record is finished when it returns (a
    driver stopped meanwhile offers the 2x again on resume: the 1x waits in the run's
    ``pending/``).
    """

    def __init__(self, evo, dispatcher: Dispatcher, parallel: int = 2, rollout: bool = True):
        self.evo = evo
        self.dispatcher = dispatcher
        self.parallel = max(1, parallel)
        self.rollout = rollout
        self.out: dict[str, Candidate] = {}  # job id -> the candidate it evaluates remotely
        self.queued: list[dict] = []  # offers made outside pump, sent by the next pump
        self.rollout_result: dict | None = None
        self._rollout_offered = False

    def start(self) -> None:
        self.evo.resume()

    @property
    def pending(self) -> dict[str, dict]:
        """Job id -> the record it evaluates, for each job out."""
        return {job: candidate.record for job, candidate in self.out.items()}

    def _payload(self, cid: str, job, kind: str = "evaluate") -> dict:
        """A sim's job: the EvalJob without this machine's folders (``elsewhere``), the
        limits, the run directory."""
        s = self.evo.s
        return {"kind": kind, "id": cid, **job.elsewhere().to_json(), "seconds": s.seconds,
                "memory_mb": s.memory_mb, "run_dir": str(self.evo.store.root.resolve())}

    def _offer(self, candidate: Candidate) -> dict:
        self.out[candidate.job_id] = candidate
        return self.dispatcher.offer(candidate.job_id,
                                     self._payload(candidate.record["id"], candidate.job))

    def _offer_rollout(self, best: dict) -> dict:
        plain = replace(self.evo.job(best), longer=None)
        payload = {**self._payload(best["id"], plain, kind="rollout"), "fitness": best["fitness"]}
        return self.dispatcher.offer(f"rollout-{best['id']}", payload)

    def pump(self) -> list[dict]:
        """Propose while there is room; returns the messages to publish now."""
        out = []
        while len(self.out) < self.parallel and (candidate := self.evo.ask()) is not None:
            if not candidate.finished:  # else a failure, stored already
                out.append(self._offer(candidate))
        if not self.evo.todo and not self.out and self.rollout and not self._rollout_offered:
            best = self.evo.best()
            self._rollout_offered = True
            if best is not None:
                out.append(self._offer_rollout(best))
        out, self.queued = out + self.queued, []
        out.extend(self.dispatcher.tick())
        return out

    def on_result(self, msg: dict) -> bool:
        """Takes the first result of each job; returns False for a duplicate or stray one."""
        job = msg.get("job")
        if (isinstance(job, str) and job not in self.dispatcher.jobs
                and any(r["id"] == job for r in self.evo.records)):
            self.dispatcher.duplicates += 1  # finished before a restart (results are latched)
            return False
        if not self.dispatcher.result(msg):
            return False
        if job.startswith("rollout-"):
            self.rollout_result = {**msg["result"], "node": msg["node"]}
            return True
        candidate = self.out.pop(job)
        # A sim reports how the candidate did, never what the candidate was.
        result = EvalResult.from_json({k: v for k, v in msg["result"].items()
                                       if k not in candidate.record})
        by = "evaluated_2x_by" if candidate.is_2x else "evaluated_by"
        candidate = self.evo.tell(candidate, result, **{by: msg["node"]})
        if not candidate.finished:  # the 2x training of a --fitness robust entrant
            self.queued.append(self._offer(candidate))
        return True

    @property
    def finished(self) -> bool:
        if self.evo.todo or self.out:
            return False
        return not self.rollout or (self._rollout_offered and
                                    (self.rollout_result is not None or self.evo.best() is None))

    def status(self) -> dict:
        best = self.evo.best()
        return {"done": len(self.evo.records), "total": self.evo.s.iterations + 1,
                "pending": sorted(self.out), "stats": self.evo.archive.stats(),
                "best": best and {"id": best["id"], "fitness": best["fitness"]},
                "reassigned": self.dispatcher.reassigned, "duplicates": self.dispatcher.duplicates,
                "forged": self.dispatcher.forged, "last_forged": self.dispatcher.last_forged,
                "rollout": self.rollout_result, "finished": self.finished}
