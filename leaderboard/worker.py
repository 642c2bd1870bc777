"""The verified-evaluation worker: takes queued agents (:mod:`.queue`) and runs each one in the
sandbox (:mod:`midbench.sandbox`) on every episode of its task's challenge split; the results
become the submitter's challenge entry, or the job fails with the reason.

The challenge split's directory (and the secret it was made from) must lie outside everything the
sandbox mounts (the Python installation, MidBench's source), which :func:`check_hidden` checks
before any job runs. While a job runs, a heartbeat goes to the store every
:data:`HEARTBEAT_SECONDS`; a worker that dies stops beating, and its job is queued again.
"""

from __future__ import annotations

import tempfile
import threading
import time
from pathlib import Path

from midbench.agents import AgentError
from midbench.envs.challenge import ChallengeData
from midbench.evaluate import DEFAULT_STEP_LIMIT, evaluate_challenge
from midbench.sandbox import DEFAULT_LIMITS, Limits, SandboxedAgentFile, mounted_directories

from .queue import JobQueue, unpack

HEARTBEAT_SECONDS = 30.0


def check_hidden(challenge: ChallengeData) -> None:
    """Refuse a challenge directory the sandbox would show to agents."""
    root = challenge.root.resolve()
    for mounted in mounted_directories():
        if root == mounted or mounted in root.parents:
            raise ValueError(f"the challenge split {root} is inside {mounted}, which the sandbox mounts for every "
                             "agent: keep it (and its secret) outside the Python installation and MidBench's source")


def _beating(queue: JobQueue, job_id: int, worker: str, seconds: float) -> threading.Event:
    """Start the job's heartbeat; set the returned event to stop it."""
    stop = threading.Event()

    def beat():
        while not stop.wait(seconds):
            if not queue.heartbeat(job_id, worker):
                return  # the job was requeued: this worker's answer will be ignored

    threading.Thread(target=beat, daemon=True).start()
    return stop


def run_job(queue: JobQueue, job: dict, worker: str, challenge: ChallengeData, limits: Limits = DEFAULT_LIMITS,
            step_limit: float = DEFAULT_STEP_LIMIT, bank_dir=None, episodes_per_building: int | None = None,
            heartbeat_seconds: float = HEARTBEAT_SECONDS) -> str:
    """Evaluate one claimed job and record its outcome; its final state (``done`` or ``failed``).
    ``episodes_per_building`` makes a partial evaluation, for tests only."""
    stop = _beating(queue, job["id"], worker, heartbeat_seconds)
    try:
        with tempfile.TemporaryDirectory(prefix="midbench-job-") as scratch:
            directory = Path(scratch) / "agent"
            unpack(job["archive"], directory)
            try:
                with SandboxedAgentFile(directory / job["entry"], limits) as source:
                    results = evaluate_challenge(source, job["task"], challenge, step_limit=step_limit,
                                                 bank_dir=bank_dir, episodes_per_building=episodes_per_building)
            except AgentError as error:
                queue.finish(job["id"], worker, error=str(error))
                return "failed"
    finally:
        stop.set()
    queue.finish(job["id"], worker, results=results)
    return "done"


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
