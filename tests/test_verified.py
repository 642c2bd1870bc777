"""Verified evaluations (issue 17) with real parts: a SQLite store, a challenge split made from a
secret, the bubblewrap sandbox, and a worker process killed mid-job. Agents are queued as zip
archives; the worker runs them on the challenge split, their results become challenge entries."""

import dataclasses
import io
import json
import multiprocessing
import time
import warnings
import zipfile
from datetime import timedelta
from pathlib import Path

import httpx
import pytest
from click.testing import CliRunner
from sqlalchemy import select

from midbench.cli import main
from midbench.envs.challenge import ChallengeData, make_challenge
from midbench.leaderboard.pages import board_page
from midbench.leaderboard.queue import HIDDEN_ERROR, MAX_ATTEMPTS, JobQueue, check_archive
from midbench.leaderboard.store import Store, SubmissionError, _utc, users
from midbench.leaderboard.store import jobs as jobs_table
from midbench.leaderboard.worker import check_hidden, run_job, work
from midbench.sandbox import Limits, bwrap_available

from leaderboard_server import Server
from scoring_helpers import made_up_results

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
LIMITS = Limits(cpu_seconds=300, wall_seconds=300, memory_bytes=2 << 30, processes=64, start_seconds=60)
needs_bwrap = pytest.mark.skipif(not bwrap_available(), reason="bubblewrap (bwrap) is not installed or cannot run")


def _zip(files: dict[str, str] | list[tuple[str, str]]) -> bytes:
    """A stored (uncompressed) zip of ``files``; a list of (name, text) may name a path twice. Its
    members have one fixed time: the bytes (and the test ids made of them) are the same in every
    process, as pytest-xdist's workers must collect the same ids."""
    buffer = io.BytesIO()
    with warnings.catch_warnings(), zipfile.ZipFile(buffer, "w") as archive:
        warnings.simplefilter("ignore")  # zipfile warns of a duplicate name: the point of some archives here
        for name, text in files.items() if isinstance(files, dict) else files:
            member = zipfile.ZipInfo(name, date_time=(2026, 1, 1, 0, 0, 0))
            member.external_attr = 0o600 << 16  # what writestr(name, ...) gives a file
            archive.writestr(member, text)
    return buffer.getvalue()


AGENT_TEXT = "class A:\n    def act(self, observation):\n        return 0\nagent = A()\n"
# Archives that passed the name checks and then killed every worker that unpacked them (issue 38)
FILE_AND_FOLDER = _zip({"x": "a file", "x/agent.py": AGENT_TEXT})
DAMAGED = _zip({"agent.py": AGENT_TEXT}).replace(b"return 0", b"return 1", 1)  # its CRC no longer matches


RANDOM_AGENT = _zip({"agent/random_agent.py": (EXAMPLES / "random_agent.py").read_text()})
BROKEN_AGENT = _zip({"broken.py": "class A:\n    def act(self, observation):\n        raise RuntimeError('nope')\n"
                                  "agent = A()\n"})
SLOW_AGENT = _zip({"slow.py": "import time\nclass A:\n    def act(self, observation):\n        time.sleep(0.5)\n"
                              "        return 0\nagent = A()\n"})


@pytest.fixture(scope="module")
def challenge(tmp_path_factory):
    root = tmp_path_factory.mktemp("server") / "challenge"
    return ChallengeData(root, make_challenge(root, "verified tests' secret, not a real one", log=lambda line: None))


@pytest.fixture
def queue(tmp_path):
    store = Store(str(tmp_path / "board.sqlite"))
    store.set_cap("verified_daily_cap", 3)
    return JobQueue(store), store.add_user("alice")


@pytest.mark.parametrize("archive, entry, message, status", [
    (b"not a zip", "a.py", "not a zip file", 422),
    (_zip({"../escape.py": "x"}), "../escape.py", "only relative paths", 422),
    (_zip({"/etc/agent.py": "x"}), "/etc/agent.py", "only relative paths", 422),
    (_zip({"agent.py": "x"}), "other.py", "is not a .py file of the archive", 422),
    (_zip({"weights.bin": "x"}), "weights.bin", "is not a .py file", 422),
    (FILE_AND_FOLDER, "x/agent.py", "'x' as a file and as a folder", 422),
    (DAMAGED, "agent.py", "'agent.py' is damaged", 422),
    (_zip([("agent.py", AGENT_TEXT), ("agent.py", "import os\n")]), "agent.py", "more than once", 422),
])
def test_bad_archives_are_refused_with_the_reason(archive, entry, message, status):
    with pytest.raises(SubmissionError, match=message) as refused:
        check_archive(archive, entry)
    assert refused.value.status == status


def test_the_queue_checks_the_user_the_task_the_cap_and_duplicates(queue):
    jobs, token = queue
    with pytest.raises(SubmissionError, match="token") as refused:
        jobs.submit_agent("wrong", "MidNav", RANDOM_AGENT, "agent/random_agent.py")
    assert refused.value.status == 401
    with pytest.raises(SubmissionError, match="task 'MidFly'"):
        jobs.submit_agent(token, "MidFly", RANDOM_AGENT, "agent/random_agent.py")
    first = jobs.submit_agent(token, "MidNav", RANDOM_AGENT, "agent/random_agent.py")
    assert jobs.job(first)["state"] == "queued"
    with pytest.raises(SubmissionError, match=f"job {first}") as refused:
        jobs.submit_agent(token, "MidNav", RANDOM_AGENT, "agent/random_agent.py")
    assert refused.value.status == 409
    jobs.submit_agent(token, "MidPlan", RANDOM_AGENT, "agent/random_agent.py")
    jobs.submit_agent(token, "MidNav", BROKEN_AGENT, "broken.py")
    with pytest.raises(SubmissionError, match="daily cap") as refused:
        jobs.submit_agent(token, "MidExplore", RANDOM_AGENT, "agent/random_agent.py")
    assert refused.value.status == 429
    tomorrow = _utc() + timedelta(days=1)
    assert jobs.submit_agent(token, "MidExplore", RANDOM_AGENT, "agent/random_agent.py", now=tomorrow)


def test_a_dead_worker_s_job_is_requeued_and_its_late_answer_ignored(queue):
    jobs, token = queue
    job_id = jobs.submit_agent(token, "MidNav", RANDOM_AGENT, "agent/random_agent.py")
    now = _utc()
    assert jobs.claim("w1", now)["id"] == job_id
    assert jobs.claim("w2", now + timedelta(minutes=5)) is None  # w1 is within its heartbeat
    again = jobs.claim("w2", now + timedelta(minutes=11))
    assert again["id"] == job_id and jobs.job(job_id)["attempts"] == 2
    assert not jobs.heartbeat(job_id, "w1") and not jobs.finish(job_id, "w1", error="late")
    assert jobs.finish(job_id, "w2", error="a reason")
    assert jobs.job(job_id, token)["state"] == "failed" and jobs.job(job_id, token)["error"] == "a reason"
    # what the agent raised or printed may hold what it found: only its submitter reads the reason
    other = jobs.store.add_user("mallory")
    assert jobs.job(job_id)["error"] == jobs.job(job_id, other)["error"] == HIDDEN_ERROR
    assert jobs.job(job_id, "not-a-token")["state"] == "failed"


def test_a_job_whose_worker_keeps_dying_fails_after_its_last_attempt(queue):
    jobs, token = queue
    job_id = jobs.submit_agent(token, "MidNav", RANDOM_AGENT, "agent/random_agent.py")
    now = _utc()
    for attempt in range(1, MAX_ATTEMPTS + 1):  # each worker dies mid-job: no heartbeat after the claim
        claimed = jobs.claim(f"w{attempt}", now + attempt * timedelta(minutes=11))
        assert claimed["id"] == job_id and jobs.job(job_id)["attempts"] == attempt
    assert jobs.claim("w-next", now + (MAX_ATTEMPTS + 1) * timedelta(minutes=11)) is None
    failed = jobs.job(job_id, token)
    assert failed["state"] == "failed" and failed["error"].startswith(f"gave up after {MAX_ATTEMPTS} attempts")


def test_what_a_sandboxed_agent_says_of_itself_is_checked_like_a_submission(queue):
    """An agent that monkeypatched the name check inside its sandbox got a 308-character
    mixed-script name stored as a verified entry (issue 38): the worker's results are checked again
    where the sandbox cannot reach, and refused results fail the job with the reason."""
    jobs, token = queue
    job_id = jobs.submit_agent(token, "MidNav", RANDOM_AGENT, "agent/random_agent.py")
    assert jobs.claim("w1")["id"] == job_id
    forged = made_up_results("MidNav", "scratch", [0], -6.0)
    forged.agent = "ѕсгатсһ\u200b" + "x" * 300
    before = jobs.store.submission_ids()
    assert jobs.finish(job_id, "w1", results=forged)
    failed = jobs.job(job_id, token)
    assert failed["state"] == "failed" and failed["error"].startswith("the results were not stored:")
    assert "agent name" in failed["error"] and jobs.store.submission_ids() == before


def test_a_verified_agent_whose_seeds_play_alike_fails_its_job(queue):
    """Seeds of a sandboxed agent that play the same episodes are one sample: the job fails with
    the reason (and the worker says failed, not done), and nothing is stored."""
    jobs, token = queue
    job_id = jobs.submit_agent(token, "MidNav", RANDOM_AGENT, "agent/random_agent.py")
    assert jobs.claim("w1")["id"] == job_id
    seed0 = made_up_results("MidNav", "uniform_random", [0], -6.0)
    cloned = dataclasses.replace(seed0, seeds=[0, 1],
                                 episodes=seed0.episodes + [{**e, "seed": 1} for e in seed0.episodes])
    before = jobs.store.submission_ids()
    assert jobs.finish(job_id, "w1", results=cloned) == "failed"
    failed = jobs.job(job_id, token)
    assert failed["state"] == "failed" and failed["error"].startswith("the results were not stored:")
    assert "seeds 0 and 1 of uniform_random have the same episodes" in failed["error"]
    assert jobs.store.submission_ids() == before
    assert jobs.finish(job_id, "w1", error="late") is None  # no longer running: nothing written


@pytest.mark.slow
@pytest.mark.parametrize("archive, entry", [(FILE_AND_FOLDER, "x/agent.py"), (DAMAGED, "agent.py")],
                         ids=["file-and-folder", "damaged"])
def test_a_poison_job_fails_and_the_worker_takes_the_next(queue, challenge, archive, entry):
    """A job that reached the queue around the submit checks (an older server, a hand-made row):
    the worker records its failure with the reason and goes on to the next job."""
    jobs, token = queue
    with jobs.store._writing() as connection:
        user_id = connection.execute(select(users.c.id).where(users.c.name == "alice")).scalar()
        connection.execute(jobs_table.insert().values(user_id=user_id, task="MidNav", entry=entry, archive=archive,
                                                      archive_sha256="0" * 64, state="queued", attempts=0,
                                                      created=_utc()))
    claimed = jobs.claim("w1")
    assert run_job(jobs, claimed, "w1", challenge, LIMITS, episodes_per_building=1) == "failed"
    reason = jobs.job(claimed["id"], token)["error"]
    assert reason.startswith("the worker could not evaluate it:") and "Traceback" not in reason
    assert jobs.claim("w1") is None  # nothing left running or requeued


def test_the_challenge_directory_must_be_hidden_from_the_sandbox(tmp_path):
    import midbench.envs

    inside = ChallengeData.__new__(ChallengeData)
    inside.root = Path(midbench.envs.__file__).parent / "data"
    with pytest.raises(ValueError, match="which the sandbox mounts"):
        check_hidden(inside)


@needs_bwrap
@pytest.mark.slow
def test_a_worker_runs_queued_agents_to_challenge_entries_and_failures(queue, challenge):
    jobs, token = queue
    good = jobs.submit_agent(token, "MidNav", RANDOM_AGENT, "agent/random_agent.py")
    broken = jobs.submit_agent(token, "MidNav", BROKEN_AGENT, "broken.py")
    assert work(jobs, challenge, "w1", LIMITS, once=True, log=lambda line: None, episodes_per_building=1) == 2
    done, failed = jobs.job(good, token), jobs.job(broken, token)
    assert done["state"] == "done" and done["error"] is None
    assert failed["state"] == "failed" and "broken.py:3: act(observation)" in failed["error"]
    assert "raised RuntimeError: nope" in failed["error"]
    entry = jobs.store.submission(done["submission_id"])
    assert entry["split"] == "challenge" and entry["agent"] == "uniform_random" and entry["user"] == "alice"
    assert entry["seeds"] == [0, 1, 2] and entry["episodes"] == 3 * 10  # one episode a building, a seed
    board = jobs.store.board("MidNav", "challenge")
    assert [e["agent"] for e in board["entries"]] == ["uniform_random"] and board["entries"][0]["verified"]
    assert board["entries"][0]["gap"] is None  # no self-reported test entry of it yet
    # the same agent name, self-reported on test by the same user: both boards show the gap
    test_entry = made_up_results("MidNav", "uniform_random", [0, 1, 2], mean=2.0, split="test")
    jobs.store.submit(token, json.dumps(test_entry.to_document()).encode())
    verified, reported = jobs.store.board("MidNav", "challenge")["entries"][0], jobs.store.board("MidNav", "test")
    reported = reported["entries"][0]
    assert not reported["verified"] and reported["counterpart_return"] == pytest.approx(verified["mean_return"])
    assert reported["gap"] == pytest.approx(reported["mean_return"] - verified["mean_return"]) == verified["gap"]
    page = board_page(jobs.store.board("MidNav", "test"), "2.0")
    assert "gap test - challenge" in page and "challenge return" in page
    assert "(verified)" in board_page(jobs.store.board("MidNav", "challenge"), "2.0")


def _work_in_a_process(db, root, pinned):
    store = Store(db)
    work(JobQueue(store), ChallengeData(root, pinned), "doomed", LIMITS, once=True, log=lambda line: None)


@needs_bwrap
@pytest.mark.slow
def test_a_worker_killed_mid_job_loses_nothing(queue, challenge, tmp_path, monkeypatch):
    jobs, token = queue
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # the killed worker's scratch directory stays behind: not in /tmp
    job_id = jobs.submit_agent(token, "MidNav", SLOW_AGENT, "slow.py")
    db = str(jobs.store.engine.url.database)
    process = multiprocessing.get_context("spawn").Process(target=_work_in_a_process,
                                                           args=(db, challenge.root, challenge.sha256))
    process.start()
    deadline = time.time() + 120
    while jobs.job(job_id)["state"] != "running" and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(2)  # inside the evaluation
    process.kill()
    process.join()
    assert jobs.job(job_id)["state"] == "running"  # nobody answered for it
    claimed = jobs.claim("rescuer", _utc() + timedelta(minutes=11))
    assert claimed["id"] == job_id and claimed["archive"] == SLOW_AGENT
    fast = Limits(cpu_seconds=300, wall_seconds=300, memory_bytes=2 << 30, processes=64, start_seconds=60)
    assert run_job(jobs, claimed, "rescuer", challenge, fast, step_limit=0.2, episodes_per_building=1) == "failed"
    assert "longer than the limit" in jobs.job(job_id, token)["error"] and jobs.job(job_id)["attempts"] == 2
    # the dead worker's sandbox cgroups were removed when the rescuer made its own
    assert not list(Path("/sys/fs/cgroup/pids").glob(f"midbench-sandbox-{process.pid}-*"))


ONE_SEED_AGENT = '''"""Turns left for ever: a one-seed agent that never succeeds (every episode runs its 400 steps)."""
NAME = "always_left"
SEEDS = [0]


class Agent:
    def act_batch(self, observations, episode_starts):
        return [1] * len(episode_starts)


agent = Agent()
'''


@needs_bwrap
@pytest.mark.slow
def test_an_agent_submitted_to_a_real_server_becomes_a_verified_challenge_entry(tmp_path):
    db, secret = tmp_path / "board.sqlite", tmp_path / "secret.txt"
    secret.write_text("an end-to-end test's secret, not a real one")
    runner = CliRunner()
    made = runner.invoke(main, ["leaderboard", "challenge-init", "--db", str(db), "--dir", str(tmp_path / "hidden"),
                                "--secret-file", str(secret)])
    assert made.exit_code == 0, made.output
    token = Store(str(db)).add_user("bob")
    agent = tmp_path / "mine" / "always_left.py"
    agent.parent.mkdir()
    agent.write_text(ONE_SEED_AGENT)
    server = Server(db, verified_cap=1)
    try:
        queued = runner.invoke(main, ["submit", "--agent", str(agent), "--task", "MidNav", "--server", server.url,
                                      "--token", token])
        assert queued.exit_code == 0 and "queued as job 1" in queued.output, queued.output
        capped = runner.invoke(main, ["submit", "--agent", str(agent), "--task", "MidPlan", "--server", server.url,
                                      "--token", token])
        assert capped.exit_code == 1 and "refused (429)" in capped.output, capped.output  # serve --verified-cap 1
        refused = runner.invoke(main, ["submit", "--agent", str(agent), "--task", "MidNav", "--server", server.url,
                                       "--token", "not-a-token"])
        assert refused.exit_code == 1 and "refused (401)" in refused.output
        assert httpx.get(server.url + "/api/jobs/1").json()["state"] == "queued"
        started = time.perf_counter()
        ran = runner.invoke(main, ["leaderboard", "worker", "--db", str(db), "--once"])
        assert ran.exit_code == 0 and "job 1: done" in ran.output, ran.output
        seconds = time.perf_counter() - started
        job = httpx.get(server.url + "/api/jobs/1", headers={"Authorization": f"Bearer {token}"}).json()
        assert job["state"] == "done" and job["attempts"] == 1 and job["error"] is None
        page = httpx.get(server.url + "/jobs/1.html").text
        assert "always_left.py" in page and f"submission {job['submission_id']}" in page
        assert "Verified" in httpx.get(f"{server.url}/submissions/{job['submission_id']}.html").text
        assert httpx.get(server.url + "/jobs/99.html").status_code == 404
        entry = httpx.get(f"{server.url}/api/submissions/{job['submission_id']}").json()
        assert entry["split"] == "challenge" and entry["agent"] == "always_left" and entry["episodes"] == 375
        board = httpx.get(server.url + "/api/boards/MidNav/challenge").json()
        assert [e["agent"] for e in board["entries"]] == ["always_left"]
        assert httpx.get(server.url + "/boards/MidNav-challenge.html").status_code == 200
        print(f"a complete verified MidNav evaluation of a one-seed agent: {seconds:.0f} s")
    finally:
        server.kill()


@needs_bwrap
@pytest.mark.slow
def test_a_job_s_seeds_run_as_ray_tasks_give_the_same_records(queue, challenge):
    ray = pytest.importorskip("ray", reason="the ray extra is not installed")
    jobs, token = queue
    one_seed = _zip({"always_left.py": ONE_SEED_AGENT})
    local = jobs.submit_agent(token, "MidNav", one_seed, "always_left.py")
    work(jobs, challenge, "local", LIMITS, once=True, log=lambda line: None, episodes_per_building=1)
    on_ray = jobs.submit_agent(token, "MidPlan", one_seed, "always_left.py")
    broken = jobs.submit_agent(token, "MidPlan", BROKEN_AGENT, "broken.py")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        for job_id, state in ((on_ray, "done"), (broken, "failed")):
            claimed = jobs.claim("ray-worker")
            assert claimed["id"] == job_id
            assert run_job(jobs, claimed, "ray-worker", challenge, LIMITS, episodes_per_building=1,
                           backend="ray") == state, jobs.job(job_id, token)["error"]
    finally:
        ray.shutdown()
    assert "raised RuntimeError: nope" in jobs.job(broken, token)["error"]
    entries = [jobs.store.submission(jobs.job(i)["submission_id"]) for i in (local, on_ray)]
    assert [(e["task"], e["seeds"], e["episodes"]) for e in entries] == [("MidNav", [0], 10), ("MidPlan", [0], 10)]


@needs_bwrap
@pytest.mark.slow
def test_reference_policies_become_the_challenge_board_s_reference_entries(tmp_path, challenge):
    from midbench.baselines.config import PPOConfig, RunConfig
    from midbench.baselines.train import train_run
    from midbench.baselines.zoo_agent import export_run

    config = RunConfig(task="MidNav", agent="blind", seed=0, frames=128, eval_every=128, eval_episodes=1,
                       checkpoint_every=128, final_split="val", final_episodes=1,
                       ppo=PPOConfig(n_envs=2, n_steps=64, batch_size=64, n_epochs=1))
    run_dir = train_run(config, tmp_path / "runs", progress=False).parent
    policies = tmp_path / "policies"
    export_run(run_dir, policies / "MidNav" / "blind" / "seed0")
    db = tmp_path / "board.sqlite"
    command = ["leaderboard", "verify-reference", "--db", str(db), "--policies", str(policies)]
    queued = CliRunner().invoke(main, command)
    assert queued.exit_code == 0 and "MidNav blind: queued as job 1" in queued.output, queued.output
    assert "queued or evaluated already (job 1)" in CliRunner().invoke(main, command).output
    jobs = JobQueue(Store(str(db)))
    assert work(jobs, challenge, "w1", LIMITS, once=True, log=lambda line: None, episodes_per_building=1) == 1
    job = jobs.job(1)
    assert job["state"] == "done", job["error"]
    board = jobs.store.board("MidNav", "challenge")
    [entry] = board["entries"]
    assert entry["agent"] == "blind" and entry["reference"] and entry["verified"] and entry["episodes"] == 10
    assert board["calibration"] is not None  # the challenge board's own reference blind


def test_verify_reference_says_when_no_reference_policies_ship(tmp_path):
    """None ship while the reference study study-2.1 runs: `verify-reference` with the shipped
    directory says so and how to make them, queues nothing and succeeds; an empty --policies DIR
    of the operator's own is an error."""
    from midbench.cli_leaderboard import reference_results

    shipped = sorted(p for p in (reference_results() / "policies").glob("*/*") if any(p.glob("seed*/config.json")))
    db = tmp_path / "board.sqlite"
    result = CliRunner().invoke(main, ["leaderboard", "verify-reference", "--db", str(db)])
    assert result.exit_code == 0, result.output
    queued = [line for line in result.output.splitlines() if ": queued as job " in line]
    assert len(queued) == len(shipped), result.output
    if not shipped:
        assert result.output.startswith("no reference policies ship yet") and "--policies DIR" in result.output
        assert "export_run" in result.output and JobQueue(Store(str(db))).job(1) is None
    (tmp_path / "empty").mkdir()
    result = CliRunner().invoke(main, ["leaderboard", "verify-reference", "--db", str(db), "--policies",
                                       str(tmp_path / "empty")])
    assert result.exit_code == 1 and "no exported reference runs under" in result.output, result.output


def test_reference_jobs_are_the_reference_user_s_and_outside_the_daily_cap(tmp_path):
    store = Store(str(tmp_path / "board.sqlite"))
    jobs = JobQueue(store)
    with pytest.raises(SubmissionError, match="no reference user"):
        jobs.submit_reference("MidNav", RANDOM_AGENT, "agent/random_agent.py")
    (tmp_path / "no_results").mkdir()
    store.load_reference(tmp_path / "no_results")  # the store's reference user, as every served store has
    store.set_cap("verified_daily_cap", 0)
    first = jobs.submit_reference("MidNav", RANDOM_AGENT, "agent/random_agent.py")
    assert jobs.submit_reference("MidPlan", RANDOM_AGENT, "agent/random_agent.py") == first + 1
    with pytest.raises(SubmissionError, match=f"job {first}"):
        jobs.submit_reference("MidNav", RANDOM_AGENT, "agent/random_agent.py")
    with pytest.raises(SubmissionError, match="task 'MidFly'"):
        jobs.submit_reference("MidFly", RANDOM_AGENT, "agent/random_agent.py")
