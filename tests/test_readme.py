"""The README's snippets, extracted from the README itself so it cannot drift: every Python block
runs, every `midbench ...` command of a shell block parses against the real command line
(command names, options, choices and types), without running it, and the commands on reference
results run, on every task, on reference results the test makes (none ship while the reference
study study-2.1 runs: the README's commands name files the user makes, `reference/<task>_*`)."""

import fnmatch
import glob
import json
import re
import shlex
import textwrap
import warnings
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from midbench.baselines.agents import directory_name
from midbench.cli import main
from midbench.envs.tasks import TASKS
from midbench.results import save

from scoring_helpers import made_up_results

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
REFERENCE = "reference/MidNav_"  # the README's commands on reference results (the user's own) name MidNav
USERS_RUNS = "runs/"
ENV_ASSIGNMENT = re.compile(r"^[A-Z_][A-Z0-9_]*=\S*$")


def code_blocks(language: str) -> list[tuple[int, str]]:
    """(line number, text) of each fenced block of ``language``."""
    blocks, current, start = [], None, 0
    for number, line in enumerate(README.read_text().splitlines(), 1):
        if current is None and line.strip() == f"```{language}":
            current, start = [], number
        elif current is not None and line.strip() == "```":
            blocks.append((start, textwrap.dedent("\n".join(current))))
            current = None
        elif current is not None:
            current.append(line)
    return blocks


def midbench_commands() -> list[tuple[int, list[str]]]:
    """(line, arguments after `midbench`) of every midbench command in the README's bash blocks,
    continuation lines joined, comments and environment assignments dropped."""
    commands = []
    for start, text in code_blocks("bash"):
        for offset, line in enumerate(text.replace("\\\n", " ").splitlines()):
            words = shlex.split(line, comments=True)
            while words and ENV_ASSIGNMENT.match(words[0]):
                words = words[1:]
            for command in " ".join(shlex.quote(w) for w in words).split(" && "):
                words = shlex.split(command)
                if words[:1] == ["midbench"]:
                    commands.append((start + offset + 1, words[1:]))
    return commands


def reference_commands() -> list[tuple[int, list[str]]]:
    """The README's commands on reference results alone (not those that make them from a user's
    runs or add runs to them: those only parse)."""
    return [(line, words) for line, words in midbench_commands()
            if any(w.startswith(REFERENCE) for w in words) and not any(w.startswith(USERS_RUNS) for w in words)]


def _on_task(arguments: list[str], task: str) -> list[str]:
    """``arguments`` for ``task``, with the reference files' patterns expanded as the shell would (in
    the working directory)."""
    words = []
    for word in (w.replace("MidNav", task) for w in arguments):
        matches = sorted(glob.glob(word)) if word.startswith(REFERENCE.split("/")[0] + "/") else [word]
        assert matches, f"{word} matches no reference results file"
        words += matches
    return words


def _reference_results(directory: Path, task: str) -> None:
    """Made-up reference results of ``task`` as the README makes them (`merge-results --out`): every
    seed of scratch, blind and a feature agent on the complete test split."""
    directory.mkdir()
    goal = TASKS[task].goal_reaching  # MidExplore's returns are coverage, never below 0
    for agent, mean in (("scratch", -6.0 if goal else 2.0), ("blind", -7.0 if goal else 1.8),
                        ("feature:normal", -3.0 if goal else 3.0)):
        save(made_up_results(task, agent, [0, 1, 2], mean, split="test"),
             directory / f"{task}_{directory_name(agent)}_test.json")


def _unparsed(context: click.Context) -> list[str]:
    with warnings.catch_warnings():  # click 8.2 deprecates protected_args, where groups still keep the subcommand
        warnings.simplefilter("ignore", DeprecationWarning)
        return [*context.protected_args, *context.args]


def parse(arguments: list[str]) -> click.Command:
    """Resolve and parse ``arguments`` as the shell would hand them to `midbench`, down to the
    subcommand, raising click's usage errors; nothing is run."""
    context = main.make_context("midbench", list(arguments))
    command, rest = main, _unparsed(context)
    while isinstance(command, click.Group):
        name, command, rest = command.resolve_command(context, rest)
        context = command.make_context(name, rest, parent=context)
        rest = _unparsed(context) if isinstance(command, click.Group) else []
    return command


def test_the_readme_has_snippets_to_check():
    assert len(code_blocks("python")) >= 1 and len(midbench_commands()) >= 10


@pytest.mark.parametrize("line, arguments", midbench_commands(), ids=lambda v: str(v) if isinstance(v, int) else None)
def test_every_readme_command_parses(line, arguments):
    try:
        parse(arguments)
    except click.ClickException as error:
        pytest.fail(f"README line {line}: midbench {' '.join(arguments)}: {error.format_message()}")


@pytest.mark.parametrize("task", sorted(TASKS))
def test_the_readmes_commands_on_the_reference_results_run_on_every_task(task, tmp_path, monkeypatch):
    assert len(reference_commands()) >= 2
    monkeypatch.chdir(tmp_path)  # where the reference results are, and rr.png lands
    _reference_results(tmp_path / REFERENCE.split("/")[0], task)
    for line, arguments in reference_commands():
        words = _on_task(arguments, task)
        result = CliRunner().invoke(main, words)
        assert result.exit_code == 0, f"README line {line} on {task}: {result.output}"
        if words[0] == "compare":
            rows = {row.split()[0]: row for row in result.output.splitlines() if row.strip()}
            assert "control" in rows["scratch"].split() and "blind" in rows, result.output
        else:
            assert (tmp_path / words[words.index("--out") + 1]).stat().st_size > 10_000


def test_the_readme_makes_the_reference_results_its_commands_read():
    """Its `merge-results --out reference/...` lines write files that its commands on reference
    results read (scratch and blind, the control and calibration), and nothing else."""
    made = [words[words.index("--out") + 1] for _, words in midbench_commands()
            if words[0] == "merge-results" and "--out" in words
            and words[words.index("--out") + 1].startswith(REFERENCE)]
    assert sorted(made) == [f"{REFERENCE}blind_test.json", f"{REFERENCE}scratch_test.json"]
    for line, words in reference_commands():
        patterns = [w for w in words if w.startswith(REFERENCE)]
        assert patterns and all(fnmatch.fnmatch(path, pattern) for pattern in patterns for path in made), line


@pytest.mark.parametrize("line, text", code_blocks("python"), ids=lambda v: str(v) if isinstance(v, int) else None)
def test_every_readme_python_block_runs(line, text, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # what a snippet saves lands here
    namespace = {}
    exec(compile(text, f"README.md, block at line {line}", "exec"), namespace)
    if "env" in namespace:
        namespace["env"].close()


@pytest.mark.parametrize("arguments", [["compare", "x.json", "--nope"], ["trian", "--task", "MidPlan"],
                                       ["features", "transfer", "--bank", "bank"], ["train", "--task", "MidFly"]])
def test_the_checker_catches_commands_that_would_fail(arguments):
    with pytest.raises(click.UsageError):
        parse(arguments)


def _selected(k: int, affinity: str) -> tuple[str, float]:
    result = CliRunner().invoke(main, ["select-features", "--k", str(k), "--affinity", affinity, "--json"])
    assert result.exit_code == 0, result.output
    chosen = json.loads(result.output)
    return ", ".join(chosen["features"]), chosen["delta"]


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_the_readmes_max_coverage_sets_are_the_selectors(k):
    """The sets the README prints for Taskonomy's affinities (its table) and for the shipped bank's
    matrix (the agents' sets) are what `midbench select-features` picks, with its distances."""
    text = " ".join(README.read_text().split())
    names, delta = _selected(k, "taskonomy")
    assert f"| {k} | {names} ({delta:.3f}) |" in text
    names, delta = _selected(k, "midbench")
    assert re.search(rf"k = {k} {re.escape(names)} \((covering distance )?{delta:.3f}\b", text)
