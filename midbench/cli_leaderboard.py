"""The leaderboard's commands: ``leaderboard serve|add-user|export|challenge-init|worker`` and ``submit``."""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from importlib import resources
from pathlib import Path

import click

from .cli_options import TASK_CHOICE

DEFAULT_DB = "leaderboard.sqlite"


def reference_results() -> Path:
    """The reference baseline results shipped in ``baselines/reference`` (the board starts with them).
    It may hold none: the reference study study-2.1 fills it as its agents finish (issue 37; its
    README.md), and a store without reference files loads all the same, its boards without reference
    entries."""
    return Path(str(resources.files("midbench.baselines"))) / "reference"


NO_SHIPPED_POLICIES = (
    "no reference policies ship yet (the reference study study-2.1 is in progress, issue 37: "
    "baselines/reference/README.md), so nothing was queued. To verify policies of your own, export "
    "trained runs (midbench.baselines.zoo_agent.export_run, or `python3 benchmarks/study/reference.py "
    "--runs RUNS --target DIR`) as DIR/policies/<task>/<agent>/seed<k>/ and pass --policies DIR/policies.")


def _store(db: str, reference: Path | None = None):
    from midbench.leaderboard.store import Store

    reference = reference or reference_results()
    if "://" not in db and not Path(db).exists():  # a new SQLite store: loading the reference results takes a while
        count = len(list(reference.glob("*.json")))
        click.echo(f"creating the leaderboard store {db} with the {count} reference results of {reference}", err=True)
    try:
        return Store(db, reference)
    except Exception as error:  # an unreachable URL, a newer schema, an unreadable file
        raise click.ClickException(f"cannot open the leaderboard store {db}: {error}") from None


@click.group()
def leaderboard():
    """The leaderboard: a results store, a web server, a static export."""


@leaderboard.command()
@click.option("--db", default=DEFAULT_DB, show_default=True, help="A SQLite file or any SQLAlchemy URL.")
@click.option("--host", default="127.0.0.1", show_default=True)
@click.option("--port", type=click.IntRange(1, 65535), default=8000, show_default=True)
@click.option("--daily-cap", type=click.IntRange(0),
              help="Set the store's cap of test submissions per user per UTC day (default: keep the store's, 5 "
                   "in a new store). The cap is kept in the store: `submit --db` applies it too.")
@click.option("--val-cap", type=click.IntRange(0),
              help="Set the store's cap of val submissions per user per UTC day (default: keep the store's, 20 "
                   "in a new store); kept in the store.")
@click.option("--verified-cap", type=click.IntRange(0),
              help="Set the store's cap of verified evaluations (agents sent with `midbench submit --agent`) per "
                   "user per UTC day (default: keep the store's, 2 in a new store); kept in the store.")
@click.option("--reference", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="The reference results the boards start from and are calibrated by (default: the shipped "
                   "baselines/reference/); files not in the store yet are added as reference entries.")
def serve(db, host, port, daily_cap, val_cap, verified_cap, reference):
    """Serve the leaderboard's pages and JSON API; prints where it listens and a line per request."""
    import uvicorn

    from midbench.leaderboard.server import create_app

    store = _store(db, reference)
    for name, cap in (("daily_cap", daily_cap), ("val_daily_cap", val_cap), ("verified_daily_cap", verified_cap)):
        if cap is not None:
            store.set_cap(name, cap)
    app = create_app(store)
    if not any((reference or reference_results()).glob("*.json")):
        click.echo(f"no reference results in {reference or reference_results()} (none ship until the reference "
                   "study study-2.1's agents land, issue 37): the boards have no reference blind or scratch, so no "
                   "RR_blind and no significance tests; --reference DIR takes results files of your own")
    click.echo(f"MidBench leaderboard on http://{host}:{port}/ (store {db}, {store.daily_cap} test and "
               f"{store.cap('val_daily_cap')} val submissions and {store.cap('verified_daily_cap')} verified "
               "evaluations a user a day); Ctrl+C stops it")
    sys.stdout.flush()  # before uvicorn's own lines, also when stdout is a file
    uvicorn.run(app, host=host, port=port, log_level="info", access_log=True)


def _user_command(name: str, db: str, action, done: str) -> None:
    """Run a store action on user ``name`` and print ``done`` (with ``{token}`` when it returns one)."""
    try:
        token = action(_store(db), name)
    except ValueError as error:
        raise click.ClickException(str(error)) from None
    click.echo(f"user {name}: " + done.format(token=token))


@leaderboard.command("add-user")
@click.argument("name")
@click.option("--db", default=DEFAULT_DB, show_default=True)
def add_user(name, db):
    """Create a submitter and print their token (shown only now; stored hashed)."""
    _user_command(name, db, lambda store, n: store.add_user(n), "token {token}")


@leaderboard.command("rotate-token")
@click.argument("name")
@click.option("--db", default=DEFAULT_DB, show_default=True)
def rotate_token(name, db):
    """Give a submitter a new token (printed now; the old one stops working)."""
    _user_command(name, db, lambda store, n: store.rotate_token(n), "new token {token}")


@leaderboard.command("revoke-user")
@click.argument("name")
@click.option("--db", default=DEFAULT_DB, show_default=True)
def revoke_user(name, db):
    """Stop a submitter's token from working (their entries stay on the boards)."""
    _user_command(name, db, lambda store, n: store.revoke_user(n), "token revoked")


@leaderboard.command()
@click.argument("directory", type=click.Path(file_okay=False, path_type=Path))
@click.option("--db", default=DEFAULT_DB, show_default=True)
def export(directory, db):
    """Write the board as a static site (the same pages and JSON as the server)."""
    from midbench.leaderboard.export import export_site

    written = export_site(_store(db), directory)
    click.echo(f"wrote {len(written)} files under {directory} (open {directory / 'index.html'})")


@leaderboard.command("challenge-init")
@click.option("--db", default=DEFAULT_DB, show_default=True)
@click.option("--dir", "directory", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="A new directory for the challenge split (outside the Python installation and MidBench's source).")
@click.option("--secret-file", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="A file holding the secret the buildings are made from (keep it on the server only).")
def challenge_init(db, directory, secret_file):
    """Make this server's challenge split from a secret and pin it in the store."""
    from midbench.envs.challenge import ChallengeData, make_challenge
    from midbench.leaderboard.queue import JobQueue
    from midbench.leaderboard.worker import check_hidden

    try:
        secret = secret_file.read_text()
    except OSError as error:
        raise click.ClickException(f"cannot read the secret file {secret_file}: {error.strerror}") from None
    try:
        pinned = make_challenge(directory, secret, log=click.echo)
        challenge = ChallengeData(directory, pinned)
        check_hidden(challenge)
        JobQueue(_store(db)).set_challenge(challenge)
    except ValueError as error:
        raise click.ClickException(str(error)) from None
    click.echo(f"challenge split in {directory}, pinned to {pinned}, set for {db}")


@leaderboard.command("verify-reference")
@click.option("--db", default=DEFAULT_DB, show_default=True)
@click.option("--policies", type=click.Path(file_okay=False, exists=True, path_type=Path),
              help="Exported reference runs, <task>/<agent>/seed<k>/ (default: baselines/reference/policies, "
                   "which holds none until study-2.1's agents land).")
def verify_reference(db, policies):
    """Queue the benchmark's reference policies for verified evaluations on this server's challenge
    split (as the store's reference user, outside the daily cap): their entries are the challenge
    boards' reference scratch and blind. Run the worker afterwards."""
    from midbench.leaderboard.queue import JobQueue, agent_archive
    from midbench.leaderboard.store import SubmissionError

    shipped = policies is None
    policies = policies or reference_results() / "policies"
    agent_file = reference_results().parent / "reference_agent.py"  # midbench/baselines/
    found = sorted(p for p in policies.glob("*/*") if p.is_dir() and any(p.glob("seed*/config.json")))
    if not found and shipped:  # none ship until study-2.1's agents land: a normal state, not an error
        click.echo(NO_SHIPPED_POLICIES)
        return
    if not found:
        raise click.ClickException(f"no exported reference runs under {policies} (<task>/<agent>/seed<k>/)")
    queue = JobQueue(_store(db))
    for agent_dir in found:
        task = agent_dir.parent.name
        archive, entry = agent_archive(agent_file, agent_dir)
        try:
            click.echo(f"{task} {agent_dir.name}: queued as job {queue.submit_reference(task, archive, entry)}")
        except SubmissionError as error:
            click.echo(f"{task} {agent_dir.name}: {error}")


@leaderboard.command()
@click.option("--db", default=DEFAULT_DB, show_default=True)
@click.option("--name", default=None, help="This worker's name in the store (default: host and process id).")
@click.option("--once", is_flag=True, help="Stop when the queue is empty.")
@click.option("--cpu-seconds", type=click.IntRange(1), default=3600, show_default=True, help="Per job.")
@click.option("--memory-mb", type=click.IntRange(64), default=4096, show_default=True, help="Per job.")
@click.option("--backend", type=click.Choice(["local", "ray"]), default="local", show_default=True,
              help="ray: each seed of a job is a Ray task (nodes must see the challenge directory at its path).")
@click.option("--address", help="Ray cluster address (default: start a local Ray instance).")
def worker(db, name, once, cpu_seconds, memory_mb, backend, address):
    """Run queued agents, sandboxed, on the challenge split; their results become challenge entries."""
    import os
    import socket

    from midbench.leaderboard.queue import JobQueue
    from midbench.leaderboard.worker import work

    from .sandbox import Limits, bwrap_available

    if not bwrap_available():
        raise click.ClickException("bubblewrap (bwrap) is not installed or cannot run here: apt-get install bubblewrap")
    queue = JobQueue(_store(db))
    if backend == "ray":
        try:
            import ray
        except ImportError:
            raise click.ClickException('the ray backend needs Ray: pip install -e ".[ray]"') from None
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        challenge = queue.challenge()
        limits = Limits(cpu_seconds=cpu_seconds, memory_bytes=memory_mb << 20)
        ran = work(queue, challenge, name or f"{socket.gethostname()}-{os.getpid()}", limits, once=once,
                   log=click.echo, backend=backend)
    except ValueError as error:
        raise click.ClickException(str(error)) from None
    click.echo(f"{ran} job(s) run")


@click.command()
@click.argument("results", type=click.Path(dir_okay=False, path_type=Path), required=False)
@click.option("--server", help="The leaderboard's URL, e.g. http://127.0.0.1:8000.")
@click.option("--db", help="Submit to a local store instead (a SQLite file or SQLAlchemy URL).")
@click.option("--token", required=True, help="Your token (`midbench leaderboard add-user`).")
@click.option("--curves", "curves_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Also attach these learning curves to the entry (a run directory's curves.csv).")
@click.option("--agent", "agent_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Instead of a results file: an agent file for the server to evaluate on its challenge split.")
@click.option("--files", "files_dir", type=click.Path(file_okay=False, path_type=Path),
              help="With --agent: a directory the agent loads (weights, a zoo run); sent with it.")
@click.option("--task", type=TASK_CHOICE, help="With --agent: the task.")
@click.option("--encoder", "encoder_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Also attach the card (name, parameters, SHA-256) of this encoder file to an encoder:<NAME> entry.")
@click.option("--allow-partial", is_flag=True,
              help="With --db: take a results file that misses frozen episodes (a smoke test; its entry is marked "
                   "partial, ranked after every complete one and tested against nothing).")
def submit(results, server, db, token, agent_path, files_dir, task, curves_path, encoder_path, allow_partial):
    """Submit a results file to a leaderboard server (--server) or a local store (--db); or, with
    --agent, an agent for the server to evaluate itself on its hidden challenge split."""
    from .results import ResultsError, load, refuse_identical_seeds

    if (server is None) == (db is None):
        raise click.UsageError("give exactly one of --server URL and --db DB")
    if allow_partial and db is None:
        raise click.UsageError("--allow-partial is for a local store (--db): a server takes complete results only")
    if server is not None and not server.startswith(("http://", "https://")):
        raise click.BadParameter(f"{server!r} has no scheme; allowed: an http:// or https:// URL, "
                                 f"e.g. http://{server}", param_hint="--server")
    if (results is None) == (agent_path is None):
        raise click.UsageError("give a results file, or --agent AGENT.py (with --task) for a verified evaluation")
    if agent_path is not None:
        _submit_agent(agent_path, files_dir, task, server, db, token)
        return
    try:  # the board's checks, before anything is sent
        checked = load(results, allow_partial=allow_partial)
        refuse_identical_seeds(checked.agent, checked.by_seed())
    except ResultsError as error:
        raise click.ClickException(str(error)) from None
    agent = checked.agent
    body = results.read_bytes()
    attachments = _attachments(agent, encoder_path, curves_path)
    with_what = (" with its " + " and ".join(what for what, *_ in attachments)) if attachments else ""
    if db is not None:
        submission_id = _submit_to_store(db, token, body, attachments, allow_partial)
        click.echo(f"stored as submission {submission_id} in {db}{with_what}")
    else:
        stored = _submit_to_server(server, token, body, attachments)
        click.echo(f"stored as submission {stored['id']}{with_what}: {server.rstrip('/')}{stored['url']}")


def _attachments(agent: str, encoder_path, curves_path) -> list[tuple[str, str, str, bytes]]:
    """(what, route, content type, body) of each file sent after the results, checked before anything is sent."""
    attachments = []
    if encoder_path is not None:
        attachments.append(("encoder card", "encoder", "application/json", _encoder_card(encoder_path, agent)))
    if curves_path is not None:
        from midbench.leaderboard.curves import CurvesError, parse_curves

        try:
            curves = curves_path.read_bytes()
            parse_curves(curves)
        except (OSError, CurvesError) as error:
            raise click.ClickException(f"{curves_path}: {error}") from None
        attachments.append(("curves", "curves", "text/csv", curves))
    return attachments


@contextmanager
def _refusal_as_error():
    """A local store's refusal (SubmissionError) as the command's error, as a server's would be."""
    from midbench.leaderboard.store import SubmissionError

    try:
        yield
    except SubmissionError as error:
        raise click.ClickException(str(error)) from None


def _submit_to_store(db, token, body: bytes, attachments, allow_partial: bool) -> int:
    with _refusal_as_error():
        store = _store(db)
        submission_id = store.submit(token, body, allow_partial=allow_partial)
        attach = {"curves": store.attach_curves, "encoder": store.attach_encoder}
        for _, route, _, content in attachments:
            attach[route](token, submission_id, content)
    return submission_id


def _submit_to_server(server: str, token, body: bytes, attachments) -> dict:
    stored = _post(server, "/api/submissions", body, token, "application/json")
    for what, route, content_type, content in attachments:
        try:
            _post(server, f"/api/submissions/{stored['id']}/{route}", content, token, content_type)
        except click.ClickException as error:
            raise click.ClickException(f"stored as submission {stored['id']}, but its {what} was "
                                       f"{error.message}") from None
    return stored


def _submit_agent(agent_path: Path, files_dir: Path | None, task: str | None, server, db, token) -> None:
    if task is None:
        raise click.UsageError("--agent needs --task: the task the server evaluates the agent on")
    if not agent_path.is_file() or agent_path.suffix != ".py":
        raise click.ClickException(f"the agent file {agent_path} does not exist or is not a Python file (.py)")
    if files_dir is not None and not files_dir.is_dir():
        raise click.ClickException(f"--files {files_dir} is not a directory")
    from midbench.leaderboard.queue import agent_archive

    archive, entry = agent_archive(agent_path, files_dir)
    if db is not None:
        from midbench.leaderboard.queue import JobQueue

        with _refusal_as_error():
            job_id = JobQueue(_store(db)).submit_agent(token, task, archive, entry)
        click.echo(f"queued as job {job_id} in {db}")
        return
    queued = _post(server, "/api/agents", archive, token, "application/zip", {"task": task, "entry": entry})
    click.echo(f"queued as job {queued['job']} ({len(archive)} bytes): {server.rstrip('/')}{queued['url']}")


def _post(server: str, route: str, body: bytes, token: str, content_type: str, params: dict | None = None) -> dict:
    """POST ``body`` to the server's ``route`` with the token; the 201 answer's JSON, or a
    ClickException with the server's reason."""
    import httpx

    try:
        response = httpx.post(server.rstrip("/") + route, params=params, content=body, timeout=300,
                              headers={"Authorization": f"Bearer {token}", "Content-Type": content_type})
    except httpx.HTTPError as error:
        raise click.ClickException(f"cannot reach {server}: {error}") from None
    if response.status_code != 201:
        raise click.ClickException(f"refused ({response.status_code}): {_reason(response)}")
    return response.json()


def _encoder_card(path: Path, agent: str) -> bytes:
    """The encoder file's card as JSON, checked against the results' agent name before anything is sent."""
    from midbench.leaderboard.encoders import EncoderCardError, parse_encoder_card

    from .features.encoder_file import EncoderError, load_encoder_file

    try:
        card = json.dumps(load_encoder_file(path).card()).encode()
        parse_encoder_card(card, agent)
    except (EncoderError, EncoderCardError) as error:
        raise click.ClickException(f"{path}: {error}") from None
    return card


def _reason(response) -> str:
    """The server's {"error": ...} of a refused request, or its raw text."""
    try:
        return response.json().get("error", response.text)
    except ValueError:
        return response.text


COMMANDS = (leaderboard, submit)
