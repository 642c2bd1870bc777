"""`midbench evaluate`: real agent files on real frozen episodes, and broken agents stopped with
an error that names the file, the line and the episode."""

import re
import shutil
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from midbench.agents import AgentError, load_agent_file
from midbench.cli import main
from midbench.envs import splits
from midbench.evaluate import evaluate
from midbench.features.networks import Encoder
from midbench.results import load

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

# forward unless the view is mostly one colour close up; the same decision in act and act_batch
DETERMINISTIC = """
import numpy as np
NAME = "deterministic"
SEEDS = [0, 1]

def decide(rgb):
    return 1 if rgb[20:44, 20:44].std() < 12 else 0

class Agent:
    def act(self, observation):
        return decide(observation["rgb"])
    {batch}

def make_agent(seed):
    return Agent()
"""
BATCH_METHOD = """def act_batch(self, observations, episode_starts):
        return [decide(rgb) for rgb in observations["rgb"]]"""


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.mark.slow
def test_example_agents_run_and_write_loadable_results(tmp_path):
    out = tmp_path / "random.json"
    result = CliRunner().invoke(main, ["evaluate", str(EXAMPLES / "random_agent.py"), "--task", "MidNav", "--split",
                                       "val", "--seeds", "0,2", "--episodes", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    results = load(out, allow_partial=True)
    assert results.agent == "uniform_random" and results.seeds == [0, 2] and len(results.episodes) == 12
    from midbench.compare import collect

    from scoring_helpers import made_up_results
    board = collect([results, made_up_results("MidNav", "random_actions", [0, 1, 2], -9.0)])  # the zoo's agent
    assert set(board[("MidNav", "val")]) == {"uniform_random", "random_actions"}  # its own name: no clash
    assert all(e["success"] in (True, False) and e["coverage_m2"] is None for e in results.episodes)
    scripted = evaluate(EXAMPLES / "scripted_agent.py", "MidExplore", "val", episodes_per_building=1, progress=False)
    assert all(e["coverage_m2"] > 0 and e["success"] is None and e["length"] == 1000 for e in scripted.episodes)


def test_lockstep_batches_give_the_same_episodes_as_one_at_a_time(tmp_path):
    single = _write(tmp_path, "single.py", DETERMINISTIC.format(batch=""))
    batched = _write(tmp_path, "batched.py", DETERMINISTIC.format(batch=BATCH_METHOD))
    kwargs = dict(task="MidPlan", split="val", seeds=[1], buildings=["large_val_00"], episodes_per_building=5,
                  progress=False)
    a = evaluate(single, **kwargs)
    b = evaluate(batched, batch=3, **kwargs)
    assert a.episodes == b.episodes
    frozen = splits.load_episodes("MidPlan", "large_val_00")[:5]
    assert [e["episode_id"] for e in a.episodes] == [e.episode_id for e in frozen]


def test_an_act_batch_that_takes_running_is_told_which_slots_have_an_episode(tmp_path):
    """``running`` is False exactly where a slot has no episode left: every running slot steps once a
    call, so the running slots of all calls add up to the episodes' steps; a parked slot's action is
    never used (this agent answers an action outside the space there)."""
    from midbench.evaluate import Chunk, ChunkRunner

    told = _write(tmp_path, "told.py", DETERMINISTIC.format(batch="""def act_batch(self, observations, episode_starts, running):
        RUNNING.append(running.copy())
        return [decide(rgb) if on else 99 for rgb, on in zip(observations["rgb"], running)]""") + "RUNNING = []\n")
    batched = _write(tmp_path, "batched.py", DETERMINISTIC.format(batch=BATCH_METHOD))
    chunk = Chunk(1, "large_val_00", tuple(range(5)))
    sources = [load_agent_file(told), load_agent_file(batched)]
    episodes = []
    for source in sources:
        runner = ChunkRunner(source, "MidPlan", "val", 3, step_limit=60.0)
        episodes.append(runner.run(chunk))
        runner.close()
    assert episodes[0] == episodes[1]
    calls = sources[0].module.RUNNING
    assert sum(int(r.sum()) for r in calls) == sum(e["length"] for e in episodes[0])
    assert any(not r.all() for r in calls)  # some calls had parked slots


@pytest.mark.slow
def test_worker_processes_give_the_same_results(tmp_path):
    batched = _write(tmp_path, "batched.py", DETERMINISTIC.format(batch=BATCH_METHOD))
    kwargs = dict(task="MidNav", split="val", seeds=[0, 1], episodes_per_building=2, progress=False)
    assert evaluate(batched, workers=2, **kwargs).episodes == evaluate(batched, workers=1, **kwargs).episodes


@pytest.mark.slow
def test_feature_agents_get_features_instead_of_rgb(tmp_path):
    torch.manual_seed(0)
    torch.save(Encoder().state_dict(), tmp_path / "normal.pt")
    agent = _write(tmp_path, "features.py", """
        FEATURES = ["normal"]
        class Agent:
            def act(self, observation):
                assert "rgb" not in observation and observation["features"].shape == (8, 16, 16)
                return 0 if observation["features"].mean() > -10 else 1
        agent = Agent()
    """)
    results = evaluate(agent, "MidNav", "val", episodes_per_building=1, bank_dir=tmp_path, progress=False)
    assert len(results.episodes) == 3
    with pytest.raises(AgentError, match="no weights for feature 'normal'"):
        evaluate(agent, "MidNav", "val", episodes_per_building=1, bank_dir=tmp_path / "missing", progress=False)


@pytest.mark.parametrize("source, message", [
    ("def make_agent(seed):\n    return 1 +\n", r"bad\.py:2: syntax error"),
    ("x = 1\n", "defines no agent: it needs make_agent"),
    ("import numpy\nraise RuntimeError('no checkpoint here')\n", r"bad\.py:2: importing the agent file raised "
                                                                 "RuntimeError: no checkpoint here"),
    ("SEEDS = 'abc'\ndef make_agent(seed):\n    return None\n", "SEEDS must be a non-empty list"),
    ("FEATURES = ['depth']\nagent = None\n", "FEATURES: .*depth"),
    ("agent = object()\n", "has neither act"),
    ("import sys\nsys.exit(0)\n", r"bad\.py:2: importing the agent file raised SystemExit"),
    ("import sys\nclass A:\n    def act(self, o):\n        sys.exit(3)\nagent = A()\n",
     r"bad\.py:4: act\(observation\) in episode .* called sys.exit\(3\); an agent may not exit"),
    ("raise KeyboardInterrupt\n", r"bad\.py:1: importing the agent file raised KeyboardInterrupt"),
    ("class A:\n    def act(self, o):\n        raise KeyboardInterrupt\nagent = A()\n",
     r"bad\.py:3: act\(observation\) in episode .* raised KeyboardInterrupt \(not a Ctrl-C\)"),
])
def test_broken_agent_files_name_the_file_and_line(tmp_path, source, message):
    path = _write(tmp_path, "bad.py", source)
    with pytest.raises(AgentError, match=message):
        evaluate(path, "MidPlan", "val", episodes_per_building=1, progress=False)


@pytest.mark.parametrize("act_body, message", [
    ("        if self.steps == 3:\n            raise ValueError('lost')\n        return 0",
     r"bad\.py:9: act\(observation\) in episode nav_val_00/000 \(seed 0\) raised ValueError: lost"),
    ("        return 7", r"action 7 in episode nav_val_00/\S+ \(seed 0\) \(step 0\) is outside the action space"),
    ("        return 0.5", "action 0.5 .* is outside the action space"),
    ("        while True:\n            pass", r"took longer than the limit of 0.2 s .* in episode nav_val_00"),
])
def test_failing_agents_are_stopped_naming_the_episode_and_leave_no_results_file(tmp_path, act_body, message):
    path = _write(tmp_path, "bad.py", "class Agent:\n    steps = 0\n\n    def act(self, observation):\n"
                                      "        self.steps += 1\n" + "\n" * 2 + act_body + "\n\n\nagent = Agent()\n")
    out = tmp_path / "results.json"
    result = CliRunner().invoke(main, ["evaluate", str(path), "--task", "MidNav", "--split", "val", "--episodes",
                                       "1", "--step-limit", "0.2", "--out", str(out)])
    assert result.exit_code == 1
    assert re.search(message, result.output), result.output
    assert not out.exists() and not list(tmp_path.glob(".*partial"))


def test_partial_evaluations_get_their_own_file_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(main, ["evaluate", str(EXAMPLES / "random_agent.py"), "--task", "MidPlan", "--split",
                                       "val", "--seeds", "0", "--episodes", "1"])
    assert result.exit_code == 0, result.output
    assert "partial: 3 of the 120 frozen episodes" in result.output
    assert (tmp_path / "results" / "uniform_random_MidPlan_val_partial.json").is_file()
    assert not (tmp_path / "results" / "uniform_random_MidPlan_val.json").exists()
    result = CliRunner().invoke(main, ["evaluate", str(EXAMPLES / "random_agent.py"), "--task", "MidPlan", "--split",
                                       "val", "--episodes", "60"])
    assert result.exit_code == 1 and "episodes 60 is more than any chosen building" in result.output
    assert "allowed: 1 to 40" in result.output


def test_an_agent_that_acts_the_same_whatever_its_seed_is_warned_and_refused_by_compare(tmp_path):
    """Its seeds are one sample: the file is written (it is what the agent did), with a warning, and
    compare refuses it rather than count it as two seeds."""
    path = _write(tmp_path, "forward.py", "SEEDS = [0, 1]\n\nclass Agent:\n    def act(self, observation):\n"
                                          "        return 0\n\n\ndef make_agent(seed):\n    return Agent()\n")
    out = tmp_path / "forward.json"
    result = CliRunner().invoke(main, ["evaluate", str(path), "--task", "MidPlan", "--split", "val", "--episodes",
                                       "1", "--out", str(out)])
    assert result.exit_code == 0 and out.is_file(), result.output
    assert "warning: seeds 0 and 1 of forward have the same episodes" in result.output
    assert "give it one seed" in result.output
    result = CliRunner().invoke(main, ["compare", str(out), "--control", "forward", "--calibrate", "forward",
                                       "--allow-partial"])
    assert result.exit_code == 1 and "seeds 0 and 1 of forward have the same episodes" in result.output


def test_agent_file_attributes():
    agent_file = load_agent_file(EXAMPLES / "random_agent.py")
    assert (agent_file.name, agent_file.seeds, agent_file.features) == ("uniform_random", [0, 1, 2], [])
    with pytest.raises(AgentError, match="seed 5 is not one of the file's SEEDS"):
        agent_file.make(5)
    with pytest.raises(ValueError, match=r"seeds \[9\] are not in the SEEDS of random_agent.py; allowed: \[0, 1, 2\]"):
        evaluate(EXAMPLES / "random_agent.py", "MidNav", "val", seeds=[0, 9], progress=False)
    with pytest.raises(ValueError, match=r"seeds \[1, 1\] name a seed twice"):
        evaluate(EXAMPLES / "random_agent.py", "MidNav", "val", seeds=[1, 1], progress=False)
    with pytest.raises(ValueError, match="split 'train' is not allowed"):
        evaluate(EXAMPLES / "random_agent.py", "MidNav", "train", progress=False)
    with pytest.raises(ValueError, match="buildings"):
        evaluate(EXAMPLES / "random_agent.py", "MidNav", "val", buildings=["nowhere"], progress=False)


def test_a_lockstep_batch_larger_than_a_chunk_is_not_cut_short():
    from midbench.evaluate import CHUNK, plan_chunks

    main = splits.buildings("MidNav", "test")[0]  # 105 episodes
    sizes = {batch: [len(c.indices) for c in plan_chunks("MidNav", "test", [0], [main], batch=batch)]
             for batch in (8, 32)}
    assert sizes == {8: [CHUNK] * 4 + [5], 32: [32, 32, 32, 9]}


@pytest.mark.slow
def test_a_whole_building_is_every_frozen_episode_of_it_in_order():
    results = evaluate(EXAMPLES / "scripted_agent.py", "MidNav", "val", buildings=["nav_val_01"], progress=False)
    frozen = splits.load_episodes("MidNav", "nav_val_01")
    assert [e["episode_id"] for e in results.episodes] == [e.episode_id for e in frozen]
    assert np.isfinite([e["return"] for e in results.episodes]).all()


def test_envs_made_once_per_building_give_the_same_episodes_as_fresh_ones(tmp_path):
    from midbench.evaluate import Chunk, ChunkRunner

    agent_file = load_agent_file(_write(tmp_path, "batched.py", DETERMINISTIC.format(batch=BATCH_METHOD)))
    first, second = splits.buildings("MidNav", "val")[:2]
    chunks = [Chunk(0, first, (0, 1, 2)), Chunk(1, first, (3, 4)), Chunk(0, second, (0, 1)), Chunk(0, first, (5,))]
    kept = ChunkRunner(agent_file, "MidNav", "val", batch=3, step_limit=2.0)
    reused = []
    for chunk in chunks:
        reused.append(kept.run(chunk))
        if chunk is chunks[0]:
            envs = list(kept._envs)
        if chunk is chunks[1]:
            assert kept._envs == envs  # the same env objects served the next chunk of the building
    kept.close()
    fresh = []
    for chunk in chunks:
        runner = ChunkRunner(agent_file, "MidNav", "val", batch=3, step_limit=2.0)
        fresh.append(runner.run(chunk))
        runner.close()
    assert reused == fresh


@pytest.mark.slow
def test_an_error_is_printed_after_the_progress_bar_not_on_it(tmp_path):
    agent = _write(tmp_path, "fails.py", """
        NAME = "fails"
        SEEDS = [0]

        class Fails:
            steps = 0

            def act(self, observation):
                self.steps += 1
                return 0 if self.steps < 30 else 1 / 0

        def make_agent(seed):
            return Fails()
    """)
    done = subprocess.run([shutil.which("midbench"), "evaluate", str(agent), "--task", "MidPlan", "--split", "val"],
                          capture_output=True, text=True)
    assert done.returncode == 1
    before, error, after = done.stderr.partition("Error:")
    assert error and "ZeroDivisionError" in after and before.endswith("\n")  # the bar's line is ended first
    assert "episode" not in after.split("\n", 1)[-1]  # and the bar is not drawn again after the message


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def _with_ctrl_c() -> None:
    """A child's SIGINT as in a terminal: a test run as a background job (``pytest &``) inherits
    SIGINT ignored, and a Python started so never raises KeyboardInterrupt."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads child processes from Linux's /proc")
@pytest.mark.parametrize("how", ["SIGKILL", "SIGINT"])
def test_workers_end_with_the_evaluation(how, tmp_path):
    import os
    import signal
    import time

    command = [shutil.which("midbench"), "evaluate", str(EXAMPLES / "scripted_agent.py"), "--task", "MidExplore",
               "--split", "val", "--workers", "2", "--out", str(tmp_path / "r.json")]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                               preexec_fn=_with_ctrl_c)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and len(_children(process.pid)) < 2:
            time.sleep(0.2)
        time.sleep(3)  # the workers are inside their first chunks
        workers = _children(process.pid)
        assert len(workers) >= 2
        start = time.time()
        if how == "SIGKILL":
            process.kill()
        else:
            os.killpg(process.pid, signal.SIGINT)  # what Ctrl-C in a terminal sends to the whole group
        process.wait(timeout=30)
        while time.time() - start < 20 and any(_alive(w) for w in workers):
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), f"workers still running {time.time() - start:.0f} s after {how}"
        assert time.time() - start < 20
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)


@pytest.mark.slow
def test_ctrl_c_inside_agent_code_still_interrupts(tmp_path):
    """A KeyboardInterrupt the agent raises is its error; a real Ctrl-C while its act() runs is not."""
    import signal
    import time

    path = _write(tmp_path, "slow.py", """\
        import pathlib
        import time

        class Agent:
            def act(self, observation):
                pathlib.Path(__file__).with_suffix(".started").touch()
                time.sleep(0.5)
                return 0

        agent = Agent()
        """)
    command = [shutil.which("midbench"), "evaluate", str(path), "--task", "MidNav", "--split", "val",
               "--workers", "1", "--out", str(tmp_path / "r.json")]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               preexec_fn=_with_ctrl_c)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not path.with_suffix(".started").exists():
            time.sleep(0.1)
        time.sleep(0.2)  # inside act's sleep
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode != 0
    assert "Aborted" in output and "not a Ctrl-C" not in output, output
    assert not (tmp_path / "r.json").exists()


def test_an_evaluation_runs_one_torch_thread_unless_told_otherwise(tmp_path, monkeypatch):
    """Beside another process, torch's default of a thread a core made an evaluation 5x slower."""
    agent = _write(tmp_path, "threads.py", """
        import torch
        NAME = "threads"
        class Forward:
            def act(self, observation):
                return 0
        def make_agent(seed):
            open("threads.txt", "a").write(f"{torch.get_num_threads()}\\n")
            return Forward()
        """)
    monkeypatch.chdir(tmp_path)
    before = torch.get_num_threads()
    try:
        for extra in ([], ["--threads", "2"]):
            result = CliRunner().invoke(main, ["evaluate", str(agent), "--task", "MidNav", "--split", "val",
                                               "--episodes", "1", *extra])
            assert result.exit_code == 0, result.output
    finally:
        torch.set_num_threads(before)
    assert (tmp_path / "threads.txt").read_text().split() == ["1", "2"]
