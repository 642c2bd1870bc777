"""The queue of verified evaluations: agents submitted to be run by the server on the challenge split.

A job is an agent file and what it loads (a zip archive, checked here: relative paths only, a size
and file-count limit, the agent file inside) for one task. Its states: ``queued`` -> ``running``
(a worker claimed it) -> ``done`` (its results are a ``challenge`` submission of the job's user, on
the task's challenge board) or ``failed`` (with the reason the worker gave: the agent's error, a
limit it hit). Everything is in the store, in write transactions, so a worker that dies
mid-evaluation loses nothing: a running job whose heartbeat is older than ``stale_after`` goes back
to the queue at the next claim, and a late answer from the worker that lost it is ignored.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from datetime import datetime, timedelta
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING

from sqlalchemy import func, select

from midbench.envs.tasks import TASKS
from midbench.results import Results, ResultsError, check_contents

from .board import REFERENCE_USER
from .store import MAX_ID, Store, SubmissionError, _utc, jobs, meta, users

if TYPE_CHECKING:  # the simulator's modules: the web server never loads them
    from midbench.envs.challenge import ChallengeData

MAX_ARCHIVE_BYTES = 64 << 20  # compressed, as uploaded
MAX_UNPACKED_BYTES = 256 << 20
MAX_ARCHIVE_FILES = 2000
STALE_AFTER = timedelta(minutes=10)
MAX_ATTEMPTS = 3  # a job whose worker stopped answering this many times fails instead of going back in the queue
MAX_ERROR_CHARACTERS = 4000
HIDDEN_ERROR = "the reason is shown to the job's submitter only: GET /api/jobs/<id> with their token"
MAX_PATH = 200  # the agent file's path in its archive, the challenge directory's (the store's columns)


def check_archive(archive: bytes, entry: str) -> list[str]:
    """The file names of an agent archive (a zip), checked; SubmissionError (422 or 413) says why not."""
    if len(archive) > MAX_ARCHIVE_BYTES:
        raise SubmissionError(f"the agent archive is {len(archive)} bytes; at most {MAX_ARCHIVE_BYTES} are taken", 413)
    try:
        with zipfile.ZipFile(io.BytesIO(archive)) as opened:
            members = opened.infolist()
    except zipfile.BadZipFile as error:
        raise SubmissionError(f"the agent archive is not a zip file: {error}", 422) from None
    if len(members) > MAX_ARCHIVE_FILES:
        raise SubmissionError(f"the agent archive has {len(members)} files; at most {MAX_ARCHIVE_FILES}", 413)
    if sum(m.file_size for m in members) > MAX_UNPACKED_BYTES:
        raise SubmissionError(f"the agent archive unpacks to more than {MAX_UNPACKED_BYTES} bytes", 413)
    names = []
    for member in members:
        path = PurePosixPath(member.filename)
        if path.is_absolute() or ".." in path.parts or "\\" in member.filename:
            raise SubmissionError(f"the agent archive holds {member.filename!r}; only relative paths inside it "
                                  "are allowed", 422)
        if member.external_attr >> 28 == 0o12:  # a symbolic link
            raise SubmissionError(f"the agent archive holds a symbolic link ({member.filename!r}); files only", 422)
        names.append(str(path))
    _check_unpackable(archive, members, names)
    if len(entry) > MAX_PATH or not entry.endswith(".py") or entry not in names:
        raise SubmissionError(f"the agent file {entry!r} is not a .py file of the archive", 422)
    return names


def _check_unpackable(archive: bytes, members: list[zipfile.ZipInfo], names: list[str]) -> None:
    """Refuse (422) what would pass the name checks and then fail to unpack in the worker: a path
    given twice, a path that is a file and a folder's name, a damaged member (its CRC or header)."""
    files = [name for member, name in zip(members, names, strict=True) if not member.is_dir()]
    repeated = sorted({name for name in files if files.count(name) > 1})
    if repeated:
        raise SubmissionError(f"the agent archive holds {repeated[0]!r} more than once; each path once", 422)
    folders = {str(parent) for name in names for parent in PurePosixPath(name).parents if str(parent) != "."}
    clash = sorted(folders.intersection(files))
    if clash:
        raise SubmissionError(f"the agent archive holds {clash[0]!r} as a file and as a folder; one or the other", 422)
    try:
        with zipfile.ZipFile(io.BytesIO(archive)) as opened:
            damaged = opened.testzip()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as error:
        raise SubmissionError(f"the agent archive cannot be unpacked: {error}", 422) from None
    if damaged is not None:
        raise SubmissionError(f"the agent archive's {damaged!r} is damaged (its CRC does not match)", 422)


def agent_archive(agent_path: Path, files_dir: Path | None = None) -> tuple[bytes, str]:
    """A zip of the agent file (at the top) and the directory it loads (under the directory's name),
    and the agent file's path inside it."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.write(agent_path, agent_path.name)
        for path in sorted(files_dir.rglob("*")) if files_dir else []:
            if path.is_file() and not path.is_symlink():
                archive.write(path, f"{files_dir.name}/{path.relative_to(files_dir)}")
    return buffer.getvalue(), agent_path.name


def unpack(archive: bytes, directory: Path) -> None:
    """Unpack a checked archive into ``directory`` (its paths were checked to stay inside)."""
    with zipfile.ZipFile(io.BytesIO(archive)) as opened:
        for member in opened.infolist():
            target = directory / member.filename
            if member.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(opened.read(member))


def _day(now: datetime) -> tuple[datetime, datetime]:
    start = now.replace(hour=0, minute=0, second=0, microsecond=0)
    return start, start + timedelta(days=1)


class JobQueue:
    """The jobs of a :class:`~.store.Store`."""

    def __init__(self, store: Store):
        self.store = store

    def set_challenge(self, challenge: ChallengeData) -> None:
        """Make ``challenge`` the split this server's verified evaluations run on (its directory and
        its manifest's SHA-256, which pins it, are kept in the store)."""
        root = str(challenge.root.resolve())
        if len(root) > MAX_PATH:
            raise ValueError(f"the challenge directory's path is {len(root)} characters; at most {MAX_PATH}")
        with self.store._writing() as connection:
            connection.execute(meta.delete().where(meta.c.key.in_(("challenge_dir", "challenge_sha256"))))
            connection.execute(meta.insert(), [{"key": "challenge_dir", "value": root},
                                               {"key": "challenge_sha256", "value": challenge.sha256}])

    def challenge(self) -> ChallengeData:
        """The pinned challenge split; ValueError when the server has none yet."""
        from midbench.envs.challenge import ChallengeData
        with self.store.engine.connect() as connection:
            values = dict(connection.execute(select(meta.c.key, meta.c.value).where(
                meta.c.key.in_(("challenge_dir", "challenge_sha256")))).all())
        if len(values) < 2:
            raise ValueError("this leaderboard has no challenge split yet: `midbench leaderboard challenge-init`")
        return ChallengeData(values["challenge_dir"], values["challenge_sha256"])

    def submit_agent(self, token: str | None, task: str, archive: bytes, entry: str,
                     now: datetime | None = None) -> int:
        """Queue an agent for a verified evaluation on ``task``'s challenge split; the job's id."""
        now = _utc(now)
        with self.store._writing() as connection:
            user = self.store._user(connection, token)
            start, end = _day(now)
            today = connection.execute(select(func.count()).select_from(jobs).where(
                jobs.c.user_id == user.id, jobs.c.created >= start, jobs.c.created < end)).scalar()
            if today >= self.store._cap(connection, "verified_daily_cap"):
                raise SubmissionError(f"user {user.name!r} has queued {today} verified evaluations today (UTC), the "
                                      "daily cap", 429)
            return self._queue(connection, user.id, task, archive, entry, now)

    def submit_reference(self, task: str, archive: bytes, entry: str, now: datetime | None = None) -> int:
        """Queue a reference agent (the benchmark's own, ``baselines/reference/policies``) as the
        store's reference user, outside the daily cap: its challenge entry is a reference entry, so
        the challenge boards get their own control and calibration."""
        with self.store._writing() as connection:
            user_id = connection.execute(select(users.c.id).where(users.c.name == REFERENCE_USER)).scalar()
            if user_id is None:
                raise SubmissionError("this store has no reference user yet: open it with the reference results", 422)
            return self._queue(connection, user_id, task, archive, entry, _utc(now))

    @staticmethod
    def _queue(connection, user_id: int, task: str, archive: bytes, entry: str, now: datetime) -> int:
        if task not in TASKS:
            raise SubmissionError(f"task {task!r} is not allowed; allowed: {', '.join(TASKS)}", 422)
        check_archive(archive, entry)
        digest = hashlib.sha256(archive).hexdigest()
        same = connection.execute(select(jobs.c.id).where(
            jobs.c.user_id == user_id, jobs.c.task == task, jobs.c.archive_sha256 == digest,
            jobs.c.entry == entry, jobs.c.state != "failed")).first()
        if same:
            raise SubmissionError(f"this agent is queued or evaluated already (job {same.id})", 409)
        return int(connection.execute(jobs.insert().values(
            user_id=user_id, task=task, entry=entry, archive=archive, archive_sha256=digest, state="queued",
            attempts=0, created=now)).inserted_primary_key[0])

    def claim(self, worker: str, now: datetime | None = None, stale_after: timedelta = STALE_AFTER) -> dict | None:
        """The oldest queued job, now running for ``worker``, or None. Jobs of dead workers are
        requeued first, unless they were tried :data:`MAX_ATTEMPTS` times: those fail."""
        now = _utc(now)
        with self.store._writing() as connection:
            stale = (jobs.c.state == "running") & (jobs.c.heartbeat < now - stale_after)
            connection.execute(jobs.update().where(stale, jobs.c.attempts >= MAX_ATTEMPTS).values(
                state="failed", finished=now, error=f"gave up after {MAX_ATTEMPTS} attempts: each time, its worker "
                                                    "stopped answering during the evaluation"))
            connection.execute(jobs.update().where(stale).values(state="queued", worker=None))
            row = connection.execute(select(jobs.c.id, jobs.c.task, jobs.c.entry, jobs.c.archive)
                                     .where(jobs.c.state == "queued").order_by(jobs.c.id).limit(1)
                                     .with_for_update()).mappings().first()
            if row is None:
                return None
            connection.execute(jobs.update().where(jobs.c.id == row["id"]).values(
                state="running", worker=worker, started=now, heartbeat=now, attempts=jobs.c.attempts + 1))
            return dict(row)

    def heartbeat(self, job_id: int, worker: str, now: datetime | None = None) -> bool:
        """Note that ``worker`` still runs the job; False when the job is no longer its own."""
        with self.store._writing() as connection:
            changed = connection.execute(jobs.update().where(
                jobs.c.id == job_id, jobs.c.state == "running", jobs.c.worker == worker).values(heartbeat=_utc(now)))
            return changed.rowcount == 1

    def finish(self, job_id: int, worker: str, results: Results | None = None, error: str | None = None,
               now: datetime | None = None) -> str | None:
        """Record a job's outcome: its results become a challenge submission of its user (and the
        board is recomputed, in the same transaction), or it failed with ``error`` or because its
        results were refused. Returns the state it ended in (``done`` or ``failed``); None (and
        nothing written) when the job is not ``worker``'s running job any more."""
        now = _utc(now)
        with self.store._writing() as connection:
            job = connection.execute(select(jobs.c.user_id).where(
                jobs.c.id == job_id, jobs.c.state == "running", jobs.c.worker == worker)).first()
            if job is None:
                return None
            values = {"state": "failed", "finished": now, "error": (error or "")[:MAX_ERROR_CHARACTERS]}
            if results is not None:
                document = results.to_document()
                body = json.dumps(document).encode()
                try:
                    check_contents(document, "the agent's results")  # as a submission's: the agent said them
                    with connection.begin_nested():
                        submission_id = self.store._insert(connection, job.user_id, results, body, now)
                    values = {"state": "done", "finished": now, "error": None, "submission_id": submission_id}
                except (ResultsError, SubmissionError) as refused:
                    values["error"] = f"the results were not stored: {refused}"
            connection.execute(jobs.update().where(jobs.c.id == job_id).values(**values))
            return values["state"]

    def job(self, job_id: int, token: str | None = None) -> dict | None:
        """A job as anyone may see it (no archive), or None (an unknown id). Why it failed can quote
        what the agent printed or raised, so the reason is shown only with its submitter's token."""
        if not 1 <= job_id <= MAX_ID:
            return None
        with self.store.engine.connect() as connection:
            row = connection.execute(select(
                jobs.c.id, jobs.c.user_id, jobs.c.task, jobs.c.entry, jobs.c.state, jobs.c.attempts, jobs.c.created,
                jobs.c.started, jobs.c.finished, jobs.c.error, jobs.c.submission_id).where(jobs.c.id == job_id)
            ).mappings().first()
        if row is None:
            return None
        record = dict(row)
        if record.pop("user_id") != self.store.user_id(token) and record["error"] is not None:
            record["error"] = HIDDEN_ERROR
        for key in ("created", "started", "finished"):
            record[key] = record[key].isoformat(timespec="seconds") if record[key] else None
        return record
