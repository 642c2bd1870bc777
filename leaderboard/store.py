"""The leaderboard's results store, behind SQLAlchemy: a SQLite file by default, any SQLAlchemy URL
(PostgreSQL for a hosted board).

Tables: ``meta`` (the schema version), ``users`` (name, SHA-256 of the token: tokens are random
256-bit strings, never stored), ``submissions`` (the checked results file, who sent it, when, and
per-seed metric arrays for the statistics), ``fingerprints`` (a digest of each submission's
episodes as a set of seeds: the duplicate check, :func:`episodes_digest`) and ``boards`` (each task and split's ranking,
recomputed in the same transaction as every submission, so a page never shows a board that does
not match the stored entries).

SQLite runs in WAL mode with ``synchronous=FULL``; every write is one transaction, so a crash
mid-write loses nothing committed and leaves no half entry. A store made by a newer schema is refused.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import re
import secrets
from datetime import datetime, timedelta, timezone
from pathlib import Path

from sqlalchemy import (
    Column,
    DateTime,
    ForeignKey,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Table,
    Text,
    UniqueConstraint,
    create_engine,
    event,
    func,
    select,
)
from sqlalchemy import text as sql_text
from sqlalchemy.engine import Engine
from sqlalchemy.exc import IntegrityError

from midbench.envs import splits
from midbench.names import skeleton
from midbench.results import Results, ResultsError, identical_seeds, parse, refuse_identical_seeds

from .board import COUNTERPART, REFERENCE_USER, compute_board
from .board import FORMAT as BOARD_FORMAT
from .curves import CurvesError, parse_curves
from .encoders import EncoderCardError, parse_encoder_card

SCHEMA_VERSION = 6  # 2: curves; 3: encoders; 4: jobs; 5: fingerprints; 6: one_sample (an older store gains the
# tables when opened)
MAX_ID = 2**63 - 1  # the largest id a database integer holds; a larger one names no submission
# Per user per UTC day; kept in the store, so every process that opens it applies the same caps.
DEFAULT_CAPS = {"daily_cap": 5,  # test submissions
                "val_daily_cap": 20,  # val submissions: a burst of junk entries moves the others' q-values
                "verified_daily_cap": 2}  # verified evaluations: each costs the server CPU hours
SPLIT_CAPS = {"test": "daily_cap", "val": "val_daily_cap"}  # the cap of a split's submissions a user a UTC day
MAX_SUBMISSION_BYTES = 16 * 1024 * 1024
MAX_USER_NAME = 40
ADD_USER_LOCK = 0x6D6964  # PostgreSQL's advisory lock that serialises add_user (look-alike names have no unique index)
USER_NAME = re.compile(rf"[A-Za-z0-9_-]{{1,{MAX_USER_NAME}}}")

metadata = MetaData()
meta = Table("meta", metadata, Column("key", String(40), primary_key=True), Column("value", String(200)))
users = Table("users", metadata,
              Column("id", Integer, primary_key=True),
              Column("name", String(MAX_USER_NAME), unique=True, nullable=False),
              Column("token_hash", String(64), unique=True, nullable=False),
              Column("created", DateTime, nullable=False))
submissions = Table("submissions", metadata,
                    Column("id", Integer, primary_key=True),
                    Column("user_id", Integer, ForeignKey("users.id"), nullable=False),
                    Column("task", String(20), nullable=False), Column("split", String(10), nullable=False),
                    Column("agent", String(80), nullable=False), Column("seeds", Text, nullable=False),
                    Column("benchmark_version", String(20), nullable=False),
                    Column("checksum", String(80), unique=True, nullable=False),
                    Column("created", DateTime, nullable=False),
                    Column("metrics", Text, nullable=False),  # {seed: {metric: [per-episode values]}}
                    Column("document", Text, nullable=False))
fingerprints = Table("fingerprints", metadata,  # what a submission's episodes are, whatever their seeds' labels say
                     Column("submission_id", Integer, ForeignKey("submissions.id"), primary_key=True),
                     Column("task", String(20), nullable=False), Column("split", String(10), nullable=False),
                     Column("digest", String(64), nullable=False),
                     UniqueConstraint("task", "split", "digest"))
one_sample = Table("one_sample", metadata,  # submissions stored before the store refused seeds that are one sample
                   Column("submission_id", Integer, ForeignKey("submissions.id"), primary_key=True),
                   Column("note", Text, nullable=False))  # which seeds: the board shows it and tests nothing
curves = Table("curves", metadata,  # learning curves a submitter attached to their entry (self-reported)
               Column("submission_id", Integer, ForeignKey("submissions.id"), primary_key=True),
               Column("data", Text, nullable=False))
encoders = Table("encoders", metadata,  # encoder cards a submitter attached to an encoder:<NAME> entry
                 Column("submission_id", Integer, ForeignKey("submissions.id"), primary_key=True),
                 Column("data", Text, nullable=False))
jobs = Table("jobs", metadata,  # agent submissions for a verified evaluation on the challenge split (queue.py)
             Column("id", Integer, primary_key=True),
             Column("user_id", Integer, ForeignKey("users.id"), nullable=False),
             Column("task", String(20), nullable=False),
             Column("entry", String(200), nullable=False),  # the agent file, a path inside the archive
             Column("archive", LargeBinary, nullable=False),  # a zip of the agent file and what it loads
             Column("archive_sha256", String(64), nullable=False),
             Column("state", String(10), nullable=False),  # queued, running, done, failed
             Column("worker", String(80)), Column("attempts", Integer, nullable=False, default=0),
             Column("created", DateTime, nullable=False), Column("started", DateTime),
             Column("heartbeat", DateTime), Column("finished", DateTime),
             Column("error", Text), Column("submission_id", Integer, ForeignKey("submissions.id")))
boards = Table("boards", metadata,
               Column("task", String(20), primary_key=True), Column("split", String(10), primary_key=True),
               Column("computed", DateTime, nullable=False), Column("data", Text, nullable=False))


class SubmissionError(ValueError):
    """A refused submission: ``status`` is the HTTP status the server answers with."""

    def __init__(self, message: str, status: int = 422):
        super().__init__(message)
        self.status = status


def _utc(moment: datetime | None = None) -> datetime:
    """Naive UTC, the one form every backend stores and compares alike."""
    moment = moment or datetime.now(timezone.utc)
    return moment.astimezone(timezone.utc).replace(tzinfo=None) if moment.tzinfo else moment


def episodes_digest(episodes: list[dict]) -> str:
    """The SHA-256 of a results file's episode records as a set of seeds: each seed's records
    (everything but the seed's label, in episode order) digested, the digests sorted. Relabelled or
    reordered seeds give the same digest; two agents that score the same but differ in any
    episode's length or collisions do not."""
    by_seed: dict[int, list[dict]] = {}
    for episode in episodes:
        by_seed.setdefault(episode["seed"], []).append({k: v for k, v in episode.items() if k != "seed"})
    seed_digests = sorted(
        hashlib.sha256(json.dumps(sorted(records, key=lambda e: (e["building"], e["episode_id"])),
                                  sort_keys=True).encode()).hexdigest() for records in by_seed.values())
    return hashlib.sha256("".join(seed_digests).encode()).hexdigest()


def _hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def _sqlite_pragmas(engine: Engine) -> None:
    @event.listens_for(engine, "connect")
    def on_connect(connection, _record):
        connection.isolation_level = None  # SQLAlchemy emits BEGIN (pysqlite's own would wait for the first write)
        cursor = connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA synchronous=FULL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA busy_timeout=30000")
        cursor.close()

    @event.listens_for(engine, "begin")
    def on_begin(connection):
        # a write transaction takes SQLite's write lock before its first read, so a check (the daily
        # cap, a duplicate) and the insert it guards never interleave with another writer's
        writing = connection.get_execution_options().get("writing", False)
        connection.exec_driver_sql("BEGIN IMMEDIATE" if writing else "BEGIN")


def database_url(db: str) -> str:
    """A SQLAlchemy URL, or a file path taken as a SQLite file. A bare ``postgresql://`` URL gets the
    psycopg (3) driver, the one ``pip install "midbench[postgresql]"`` installs (and the tests use)."""
    if db.startswith("postgresql://"):
        return "postgresql+psycopg://" + db[len("postgresql://"):]
    return db if "://" in db else f"sqlite:///{Path(db).resolve()}"


class Store:
    """The leaderboard's store at ``db`` (a SQLite file or a SQLAlchemy URL), created or migrated when
    opened; ``reference_dir``'s results files (the reference study's) are stored as the board's
    reference entries. Submissions are checked, capped and de-duplicated in one write transaction
    with the board they change (:meth:`submit`)."""

    def __init__(self, db: str, reference_dir: str | Path | None = None):
        url = database_url(db)
        try:
            self.engine = create_engine(url, connect_args={"timeout": 30} if url.startswith("sqlite") else {})
        except ModuleNotFoundError as error:
            raise ValueError(f"the database driver for {url.split('://')[0]} is not installed ({error.name}); "
                             'for PostgreSQL: pip install "midbench[postgresql]"') from None
        if url.startswith("sqlite"):
            _sqlite_pragmas(self.engine)
        self._migrate()
        self._refresh_boards()
        if reference_dir is not None:
            self.load_reference(reference_dir)

    def _refresh_boards(self) -> None:
        """Recompute the boards a MidBench of another board format stored (the submissions are the truth)."""
        with self._writing() as connection:
            stored = connection.execute(select(boards.c.task, boards.c.split, boards.c.data)).all()
            for task, split, data in stored:
                if json.loads(data).get("format") != BOARD_FORMAT:
                    self._recompute(connection, task, split, _utc())

    @contextlib.contextmanager
    def _writing(self):
        """A write transaction: SQLite's write lock from its first statement; elsewhere the rows a
        check reads are locked by the check (``FOR UPDATE``)."""
        with self.engine.connect() as connection:
            connection.execution_options(writing=True)
            with connection.begin():
                yield connection

    def _migrate(self) -> None:
        with self._writing() as connection:
            metadata.create_all(connection)
            version = connection.execute(select(meta.c.value).where(meta.c.key == "schema_version")).scalar()
            if version is None or int(version) < SCHEMA_VERSION:  # create_all added what was missing
                self._fingerprint_older_submissions(connection)
                self._set_apart_one_sample_submissions(connection)
                connection.execute(meta.delete().where(meta.c.key == "schema_version"))
                connection.execute(meta.insert().values(key="schema_version", value=str(SCHEMA_VERSION)))
            elif int(version) > SCHEMA_VERSION:
                raise RuntimeError(f"this leaderboard store has schema version {version}; this MidBench reads up to "
                                   f"{SCHEMA_VERSION}: upgrade MidBench")

    @staticmethod
    def _fingerprint_older_submissions(connection) -> None:
        """Digest the episodes of submissions stored before schema 5 (two that are the same episodes
        under other seed labels both stay: the first one keeps the fingerprint)."""
        known = set(connection.execute(select(fingerprints.c.task, fingerprints.c.split, fingerprints.c.digest)).all())
        missing = connection.execute(select(submissions.c.id, submissions.c.task, submissions.c.split,
                                            submissions.c.document)
                                     .where(submissions.c.id.not_in(select(fingerprints.c.submission_id)))
                                     .order_by(submissions.c.id))
        for row in missing:
            key = (row.task, row.split, episodes_digest(json.loads(row.document)["episodes"]))
            if key not in known:
                known.add(key)
                connection.execute(fingerprints.insert().values(submission_id=row.id, task=row.task,
                                                                split=row.split, digest=key[2]))

    def _set_apart_one_sample_submissions(self, connection) -> None:
        """Note the submissions stored before schema 6 two of whose seeds are the same episodes record for
        record (the store refuses them now): kept, and their boards recomputed, which set them apart."""
        noted = select(one_sample.c.submission_id)
        changed = set()
        ids = connection.execute(select(submissions.c.id).where(submissions.c.id.not_in(noted))).scalars().all()
        for submission_id in ids:  # one document in memory at a time (each up to 16 MB)
            row = connection.execute(select(submissions.c.id, submissions.c.task, submissions.c.split,
                                            submissions.c.document).where(submissions.c.id == submission_id)).one()
            by_seed: dict[int, list[dict]] = {}  # not Results.by_seed: parse refuses other benchmark versions
            for episode in json.loads(row.document)["episodes"]:
                by_seed.setdefault(episode["seed"], []).append(episode)
            if pair := identical_seeds(by_seed):
                note = f"seeds {pair[0]} and {pair[1]} are the same episodes, record for record: one sample, not tested"
                connection.execute(one_sample.insert().values(submission_id=row.id, note=note))
                changed.add((row.task, row.split))
        for task, split in sorted(changed):
            self._recompute(connection, task, split, _utc())

    # --- users ------------------------------------------------------------------------------------
    def add_user(self, name: str) -> str:
        """Create a user; returns their token (shown once, stored only as its hash)."""
        if not USER_NAME.fullmatch(name or ""):
            raise ValueError(f"user name {name!r} is not allowed: 1 to {MAX_USER_NAME} ASCII letters, digits, - or _ "
                             "(no look-alike letters from other scripts)")
        token = secrets.token_urlsafe(32)
        try:
            with self._writing() as connection:
                if connection.dialect.name == "postgresql":  # no row to lock yet: one add_user at a time
                    connection.execute(sql_text("SELECT pg_advisory_xact_lock(:key)"), {"key": ADD_USER_LOCK})
                for other in {REFERENCE_USER, *connection.execute(select(users.c.name)).scalars()}:
                    if other == name:
                        raise ValueError(f"user {name!r} exists already")
                    if skeleton(other) == skeleton(name):  # a few hundred users: compared here, in the write lock
                        raise ValueError(f"user name {name!r} looks like the existing user {other!r} (case, or "
                                         "look-alikes such as l, I and 1, or O and 0); choose another")
                connection.execute(users.insert().values(name=name, token_hash=_hash(token), created=_utc()))
        except IntegrityError:  # another process added the name between the check and the insert
            raise ValueError(f"user {name!r} exists already") from None
        return token

    def rotate_token(self, name: str) -> str:
        """A new token for user ``name`` (the old one stops working); returns it."""
        token = secrets.token_urlsafe(32)
        self._set_token_hash(name, _hash(token))
        return token

    def revoke_user(self, name: str) -> None:
        """User ``name``'s token stops working; their entries stay on the boards."""
        self._set_token_hash(name, "revoked:" + secrets.token_hex(16))  # no token hashes to this

    def _set_token_hash(self, name: str, token_hash: str) -> None:
        if name == REFERENCE_USER:
            raise ValueError(f"{REFERENCE_USER!r} is the store's own user for the reference results; it has no token")
        with self._writing() as connection:
            changed = connection.execute(users.update().where(users.c.name == name).values(token_hash=token_hash))
            if changed.rowcount != 1:
                raise ValueError(f"there is no user {name!r}")

    def attach_curves(self, token: str | None, submission_id: int, text: bytes | str) -> None:
        """Attach (or replace) the learning curves of one's own entry: a run directory's curves.csv."""
        try:
            rows = parse_curves(text)
        except CurvesError as error:
            raise SubmissionError(str(error), 422) from None
        with self._writing() as connection:
            user = self._user(connection, token)
            owner = self._owned(connection, user, submission_id, "attaches curves")
            connection.execute(curves.delete().where(curves.c.submission_id == submission_id))
            connection.execute(curves.insert().values(submission_id=submission_id, data=json.dumps(rows)))
            self._recompute(connection, owner.task, owner.split, _utc())

    def attach_encoder(self, token: str | None, submission_id: int, text: bytes | str) -> None:
        """Attach (or replace) the encoder card of one's own ``encoder:<NAME>`` entry."""
        with self._writing() as connection:
            user = self._user(connection, token)
            owner = self._owned(connection, user, submission_id, "attaches an encoder card")
            try:
                card = parse_encoder_card(text, owner.agent)
            except EncoderCardError as error:
                raise SubmissionError(str(error), 422) from None
            connection.execute(encoders.delete().where(encoders.c.submission_id == submission_id))
            connection.execute(encoders.insert().values(submission_id=submission_id, data=json.dumps(card)))
            self._recompute(connection, owner.task, owner.split, _utc())

    def encoder(self, submission_id: int) -> dict | None:
        """The encoder card attached to an entry, or None."""
        if not 1 <= submission_id <= MAX_ID:
            return None
        with self.engine.connect() as connection:
            data = connection.execute(select(encoders.c.data).where(encoders.c.submission_id == submission_id)).scalar()
        return json.loads(data) if data else None

    @staticmethod
    def _owned(connection, user, submission_id: int, what: str):
        """The submission's (user_id, task, split, agent), if ``user`` sent it; SubmissionError otherwise."""
        owner = connection.execute(select(submissions.c.user_id, submissions.c.task, submissions.c.split,
                                          submissions.c.agent).where(submissions.c.id == submission_id)).first() \
            if 1 <= submission_id <= MAX_ID else None
        if owner is None:
            raise SubmissionError(f"there is no submission {submission_id}", 404)
        if owner.user_id != user.id:
            raise SubmissionError(f"submission {submission_id} is not yours: only its submitter {what}", 403)
        return owner

    def curves(self, submission_id: int) -> list[dict] | None:
        if not 1 <= submission_id <= MAX_ID:
            return None
        with self.engine.connect() as connection:
            data = connection.execute(select(curves.c.data).where(curves.c.submission_id == submission_id)).scalar()
        return json.loads(data) if data else None

    def user_id(self, token: str | None) -> int | None:
        """The id of the user ``token`` belongs to, or None (no token, or none of a user)."""
        if not token:
            return None
        with self.engine.connect() as connection:
            return connection.execute(select(users.c.id).where(users.c.token_hash == _hash(token))).scalar()

    def _user(self, connection, token: str | None):
        if not token:
            raise SubmissionError("no token: send 'Authorization: Bearer <token>'", 401)
        # FOR UPDATE: one user's submissions queue on their row, so the daily cap holds under concurrency
        row = connection.execute(select(users).where(users.c.token_hash == _hash(token)).with_for_update()).first()
        if row is None:
            raise SubmissionError("the token is not valid", 401)
        return row

    # --- settings ---------------------------------------------------------------------------------
    @property
    def daily_cap(self) -> int:
        """Test submissions a user may send per UTC day (val has its own cap, ``val_daily_cap``);
        kept in the store, so every process that opens it (the server, `midbench submit --db`)
        applies the same cap."""
        return self.cap("daily_cap")

    def set_daily_cap(self, cap: int) -> None:
        self.set_cap("daily_cap", cap)

    def cap(self, name: str) -> int:
        """The store's cap ``name`` (a key of :data:`DEFAULT_CAPS`)."""
        with self.engine.connect() as connection:
            return self._cap(connection, name)

    def set_cap(self, name: str, cap: int) -> None:
        if name not in DEFAULT_CAPS:
            raise ValueError(f"cap {name!r} is not allowed; allowed: {', '.join(DEFAULT_CAPS)}")
        if not isinstance(cap, int) or isinstance(cap, bool) or cap < 0:
            raise ValueError(f"{name.replace('_', ' ')} {cap!r} is not allowed; allowed: an integer of at least 0")
        with self._writing() as connection:
            connection.execute(meta.delete().where(meta.c.key == name))
            connection.execute(meta.insert().values(key=name, value=str(cap)))

    # --- submissions ------------------------------------------------------------------------------
    def submit(self, token: str | None, body: bytes, now: datetime | None = None, allow_partial: bool = False) -> int:
        """Check and store a results file; returns its id. SubmissionError says why it is refused.
        ``allow_partial`` (a local store's smoke test, never the server's): a results file that misses
        frozen episodes is taken too; its entry is marked partial and ranked after every complete one."""
        if len(body) > MAX_SUBMISSION_BYTES:
            raise SubmissionError(f"the submission is {len(body)} bytes; at most {MAX_SUBMISSION_BYTES} are taken", 413)
        now = _utc(now)
        with self._writing() as connection:
            user = self._user(connection, token)
            results = self._checked(body, allow_partial)
            self._check_cap(connection, user, results, now)
            return self._insert(connection, user.id, results, body, now)

    @staticmethod
    def _cap(connection, name: str) -> int:
        value = connection.execute(select(meta.c.value).where(meta.c.key == name)).scalar()
        return DEFAULT_CAPS[name] if value is None else int(value)

    @staticmethod
    def _checked(body: bytes, allow_partial: bool = False) -> Results:
        try:  # complete unless allowed: every frozen episode of the split, every seed
            return parse(body, "the submission", allow_partial=allow_partial)
        except ResultsError as error:
            raise SubmissionError(str(error), 422) from None

    def _check_cap(self, connection, user, results: Results, now: datetime) -> None:
        cap_name = SPLIT_CAPS.get(results.split)
        if cap_name is None:
            return
        cap = self._cap(connection, cap_name)
        day_start = now.replace(hour=0, minute=0, second=0, microsecond=0)
        count = connection.execute(select(func.count()).select_from(submissions).where(
            submissions.c.user_id == user.id, submissions.c.split == results.split,
            submissions.c.created >= day_start, submissions.c.created < day_start + timedelta(days=1))).scalar()
        if count >= cap:
            raise SubmissionError(f"user {user.name!r} has sent {count} {results.split} submissions today (UTC), the "
                                  f"daily cap of {results.split} submissions", 429)

    def _insert(self, connection, user_id: int, results: Results, body: bytes, now: datetime) -> int:
        document = json.loads(body)
        checksum = document["checksum"]
        if connection.execute(select(submissions.c.id).where(submissions.c.checksum == checksum)).first():
            raise SubmissionError("this results file was submitted already", 409)
        by_seed = results.by_seed()
        try:  # one sample under several seed labels would count as several in every seed-level test
            refuse_identical_seeds(results.agent, by_seed)
        except ResultsError as error:
            raise SubmissionError(str(error), 422) from None
        metrics = {str(s): {m: [e[m] for e in episodes] for m in ("return", "success", "spl", "coverage_m2")}
                   for s, episodes in by_seed.items()}
        digest = episodes_digest(results.episodes)
        same = connection.execute(select(fingerprints.c.submission_id).where(
            fingerprints.c.task == results.task, fingerprints.c.split == results.split,
            fingerprints.c.digest == digest)).scalar()
        if same is not None:  # the episodes decide, not the name, the seeds' labels or order, or the time
            raise SubmissionError(f"these episodes were submitted already (submission {same}), whatever the "
                                  "agent name, seed labels or creation time say", 409)
        try:
            with connection.begin_nested():  # a lost race on a unique checksum or digest is a duplicate, not an error
                submission_id = connection.execute(submissions.insert().values(
                    user_id=user_id, task=results.task, split=results.split, agent=results.agent,
                    seeds=json.dumps(results.seeds), benchmark_version=document["benchmark_version"], checksum=checksum,
                    created=now, metrics=json.dumps(metrics), document=body.decode())).inserted_primary_key[0]
                connection.execute(fingerprints.insert().values(submission_id=submission_id, task=results.task,
                                                                split=results.split, digest=digest))
        except IntegrityError:
            raise SubmissionError("this results file was submitted already", 409) from None
        self._recompute(connection, results.task, results.split, now)
        other = COUNTERPART.get(results.split)
        if other and connection.execute(select(boards.c.task).where(boards.c.task == results.task,
                                                                    boards.c.split == other)).first():
            self._recompute(connection, results.task, other, now)  # its gaps changed too
        return int(submission_id)

    def _entries(self, connection, task: str, split: str) -> list[dict]:
        return [dict(r) for r in connection.execute(
            select(submissions.c.id, submissions.c.agent, submissions.c.seeds, submissions.c.created,
                   submissions.c.metrics, users.c.name.label("user"),
                   (curves.c.submission_id.is_not(None)).label("has_curves"), encoders.c.data.label("encoder"),
                   one_sample.c.note.label("one_sample"))
            .join(users, users.c.id == submissions.c.user_id)
            .outerjoin(curves, curves.c.submission_id == submissions.c.id)
            .outerjoin(encoders, encoders.c.submission_id == submissions.c.id)
            .outerjoin(one_sample, one_sample.c.submission_id == submissions.c.id)
            .where(submissions.c.task == task, submissions.c.split == split,
                   submissions.c.benchmark_version == splits.benchmark_version())
            .order_by(submissions.c.id)).mappings().all()]

    def _recompute(self, connection, task: str, split: str, now: datetime) -> None:
        rows = self._entries(connection, task, split)
        counterparts = {}
        if split in COUNTERPART:  # each submitter's latest entry of an agent on the other split
            for row in self._entries(connection, task, COUNTERPART[split]):
                returns = [v for seed in json.loads(row["metrics"]).values() for v in seed["return"]]
                counterparts[(row["user"], row["agent"])] = sum(returns) / len(returns)
        data = json.dumps(compute_board(task, split, rows, REFERENCE_USER, counterparts))
        connection.execute(boards.delete().where(boards.c.task == task, boards.c.split == split))
        connection.execute(boards.insert().values(task=task, split=split, computed=now, data=data))

    # --- reading ----------------------------------------------------------------------------------
    def board(self, task: str, split: str) -> dict | None:
        """The stored board of a task and split (its entries ranked, as the pages show them), or None."""
        with self.engine.connect() as connection:
            data = connection.execute(select(boards.c.data).where(boards.c.task == task,
                                                                  boards.c.split == split)).scalar()
        return json.loads(data) if data else None

    def boards(self) -> list[dict]:
        with self.engine.connect() as connection:
            rows = connection.execute(select(boards.c.data).order_by(boards.c.task, boards.c.split)).scalars().all()
        return [json.loads(r) for r in rows]

    def submission(self, submission_id: int) -> dict | None:
        """One submission as its page shows it (task, split, agent, submitter's name, seeds, episode
        count, mean return per seed, whether curves are attached, why it is set apart if it is), or
        None for an unknown id."""
        if not 1 <= submission_id <= MAX_ID:
            return None
        with self.engine.connect() as connection:
            row = connection.execute(
                select(submissions.c.id, submissions.c.task, submissions.c.split, submissions.c.agent,
                       submissions.c.seeds, submissions.c.benchmark_version, submissions.c.checksum,
                       submissions.c.created, submissions.c.metrics, users.c.name.label("user"),
                       one_sample.c.note.label("set_apart"))
                .join(users, users.c.id == submissions.c.user_id)
                .outerjoin(one_sample, one_sample.c.submission_id == submissions.c.id)
                .where(submissions.c.id == submission_id)).mappings().first()
        if row is None:
            return None
        record = dict(row)
        record["seeds"] = json.loads(record["seeds"])
        metrics = json.loads(record.pop("metrics"))
        record["episodes"] = sum(len(m["return"]) for m in metrics.values())
        record["mean_return_per_seed"] = {s: sum(m["return"]) / len(m["return"]) for s, m in metrics.items()}
        record["created"] = record["created"].isoformat(timespec="seconds")
        record["has_curves"] = self.curves(submission_id) is not None
        record["encoder"] = self.encoder(submission_id)
        return record

    def submission_ids(self) -> list[int]:
        with self.engine.connect() as connection:
            return list(connection.execute(select(submissions.c.id).order_by(submissions.c.id)).scalars())

    def load_reference(self, directory: str | Path) -> int:
        """Store the reference baseline results of ``directory`` (``*.json``) once, as the
        :data:`REFERENCE_USER`; returns how many were new."""
        files = sorted(Path(directory).glob("*.json"))
        with self._writing() as connection:
            user = connection.execute(select(users).where(users.c.name == REFERENCE_USER)).first()
            if user is None:
                user_id = connection.execute(users.insert().values(
                    name=REFERENCE_USER, token_hash=_hash(secrets.token_urlsafe(32)),
                    created=_utc())).inserted_primary_key[0]
            else:
                user_id = user.id
            known = set(connection.execute(select(submissions.c.checksum)).scalars())
            added = 0
            for path in files:
                body = path.read_bytes()
                if json.loads(body).get("checksum") in known:
                    continue
                try:
                    self._insert(connection, user_id, self._checked(body), body, _utc())
                except SubmissionError as error:
                    raise SubmissionError(f"reference results {path.name}: {error}", error.status) from None
                added += 1
        return added
