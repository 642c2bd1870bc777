"""The verified-evaluation worker: takes queued agents (:mod:`.queue`) and runs each one in the
sandbox (:mod:`midbench.sandbox`) on every episode of its task's challenge split; the results
become the submitter's challenge entry, or the job fails with the reason. With ``backend="ray"``
each seed of a job is a Ray task (one CPU), in its own sandbox, on any node of the cluster that
sees the challenge directory at the same path.

The challenge split's directory must lie outside everything the sandbox mounts (the Python
installation, MidBench's source, the agent's directory), which :func:`check_hidden` checks before
any job runs and every sandbox checks again where it is built (a Ray node too). While a job runs,
a heartbeat goes to the store every :data:`HEARTBEAT_SECONDS`; a worker that dies stops beating, and its job is queued again.
"""

from __future__ import annotations

import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

from midbench.agents import AgentError
from midbench.envs.challenge import ChallengeData
from midbench.evaluate import DEFAULT_STEP_LIMIT, evaluate_challenge
from midbench.results import Results
from midbench.sandbox import DEFAULT_LIMITS, Limits, SandboxedAgentFile, mounted_directories
from midbench.sandbox import check_hidden as check_mounts

from .queue import JobQueue, unpack

HEARTBEAT_SECONDS = 30.0


def check_hidden(challenge: ChallengeData) -> None:
    """Refuse a challenge directory the sandbox would show to agents."""
    check_mounts([challenge.root], mounted_directories())


def _beating(queue: JobQueue, job_id: int, worker: str, seconds: float) -> threading.Event:
    """Start the job's heartbeat; set the returned event to stop it."""
    stop = threading.Event()

    def beat():
        while not stop.wait(seconds):
            if not queue.heartbeat(job_id, worker):
                return  # the job was requeued: this worker's answer will be ignored

    threading.Thread(target=beat, daemon=True).start()
    return stop


def _sandboxed(archive: bytes, entry: str, limits: Limits, scratch: str, challenge: ChallengeData) -> SandboxedAgentFile:
    directory = Path(scratch) / "agent"
    unpack(archive, directory)
    return SandboxedAgentFile(directory / entry, limits, hidden=[challenge.root])


def _evaluate(job: dict, challenge: ChallengeData, limits: Limits, seeds: list[int] | None = None,
              **options) -> Results:
    """The job's agent (unpacked into a scratch directory, sandboxed) on its challenge split, here."""
    with tempfile.TemporaryDirectory(prefix="midbench-job-") as scratch:
        with _sandboxed(job["archive"], job["entry"], limits, scratch, challenge) as source:
            return evaluate_challenge(source, job["task"], challenge, seeds, **options)


def _evaluate_seed_on_ray(job: dict, root: str, pinned: str, limits: Limits, seed: int, options: dict):
    """A Ray task: one seed of the job on a node that sees the challenge directory (a shared disk)."""
    try:
        return _evaluate(job, ChallengeData(root, pinned), limits, [seed], **options)
    except AgentError as error:
        return str(error)


def _evaluate_on_ray(job: dict, challenge: ChallengeData, limits: Limits, **options) -> Results:
    """The job with each of the agent's seeds a Ray task (one CPU each); AgentError if any fails."""
    import ray

    with tempfile.TemporaryDirectory(prefix="midbench-job-") as scratch:
        with _sandboxed(job["archive"], job["entry"], limits, scratch, challenge) as probe:
            seeds = probe.seeds  # read from the agent file, inside the sandbox
    remote = ray.remote(num_cpus=1)(_evaluate_seed_on_ray)
    parts = ray.get([remote.remote(job, str(challenge.root.resolve()), challenge.sha256, limits, seed, options)
                     for seed in seeds])
    failed = [p for p in parts if isinstance(p, str)]
    if failed:
        raise AgentError(failed[0])
    return replace(parts[0], seeds=seeds, episodes=[e for part in parts for e in part.episodes])


def run_job(queue: JobQueue, job: dict, worker: str, challenge: ChallengeData, limits: Limits = DEFAULT_LIMITS,
            step_limit: float = DEFAULT_STEP_LIMIT, bank_dir=None, episodes_per_building: int | None = None,
            heartbeat_seconds: float = HEARTBEAT_SECONDS, backend: str = "local") -> str:
    """Evaluate one claimed job (``backend`` ray: its seeds as Ray tasks) and record its outcome; its
    final state: ``done``, ``failed`` (the agent failed, or its results were refused), or ``lost`` (the
    job was no longer this worker's, e.g. requeued after missed heartbeats; nothing recorded).
    ``episodes_per_building`` makes a partial evaluation, for tests only."""
    options = {"step_limit": step_limit, "bank_dir": bank_dir, "episodes_per_building": episodes_per_building}
    stop = _beating(queue, job["id"], worker, heartbeat_seconds)
    try:
        evaluate = _evaluate_on_ray if backend == "ray" else _evaluate
        results = evaluate(job, challenge, limits, **options)
    except AgentError as error:
        return _failed(queue, job, worker, str(error))
    except Exception as error:  # a job's failure, never the worker's death (issue 38)
        return _failed(queue, job, worker, f"the worker could not evaluate it: {type(error).__name__}: {error}")
    finally:
        stop.set()
    try:  # refused results end it failed, with the reason
        return queue.finish(job["id"], worker, results=results) or "lost"
    except Exception as error:
        return _failed(queue, job, worker, f"its results could not be stored: {type(error).__name__}: {error}")


def _failed(queue: JobQueue, job: dict, worker: str, reason: str) -> str:
    return queue.finish(job["id"], worker, error=reason) or "lost"


def work(queue: JobQueue, challenge: ChallengeData, worker: str, limits: Limits = DEFAULT_LIMITS, once: bool = False,
         poll_seconds: float = 5.0, log=print, **job_options) -> int:
    """Run queued jobs until interrupted (``once``: until the queue is empty); the jobs run."""
    check_hidden(challenge)
    ran = 0
    while True:
        job = queue.claim(worker)
        if job is None:
            if once:
                return ran
            time.sleep(poll_seconds)
            continue
        log(f"job {job['id']}: {job['entry']} on {job['task']} challenge")
        state = run_job(queue, job, worker, challenge, limits, **job_options)
        log(f"job {job['id']}: {state}")
        ran += 1
