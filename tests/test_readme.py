"""The README's and the docs' snippets, extracted from the pages themselves so they cannot drift:
every Python block runs, every `midbench ...` command of a shell block parses against the real
command line (command names, options, choices and types), without running it, the commands on
reference results run, on every task, on reference results the test makes (none ship while the
reference study study-2.1 runs: the pages' commands name files the user makes, `reference/<task>_*`),
the README's tour runs from start to end as a newcomer would type it, and the site builds with
warnings as errors."""

import fnmatch
import glob
import json
import os
import re
import shlex
import subprocess
import sys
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
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
README_LIMIT = 12_000  # bytes: the front door; the rest lives in docs/
REFERENCE = "reference/MidNav_"  # the pages' commands on reference results (the user's own) name MidNav
USERS_RUNS = "runs/"
ENV_ASSIGNMENT = re.compile(r"^[A-Z_][A-Z0-9_]*=\S*$")
TOUR_FIRST_COMMAND = "midbench demo"


def code_blocks(language: str, pages: list[Path] = PAGES) -> list[tuple[str, str]]:
    """("page:line", text) of each fenced block of ``language`` in ``pages``."""
    blocks = []
    for page in pages:
        current, start = None, 0
        for number, line in enumerate(page.read_text().splitlines(), 1):
            if current is None and line.strip() == f"```{language}":
                current, start = [], number
            elif current is not None and line.strip() == "```":
                blocks.append((f"{page.relative_to(ROOT)}:{start}", textwrap.dedent("\n".join(current))))
                current = None
            elif current is not None:
                current.append(line)
    return blocks


def midbench_commands() -> list[tuple[str, list[str]]]:
    """("page:line", arguments after `midbench`) of every midbench command in the pages' bash blocks,
    continuation lines joined, comments and environment assignments dropped."""
    commands = []
    for where, text in code_blocks("bash"):
        page, start = where.rsplit(":", 1)
        for offset, line in enumerate(text.replace("\\\n", " ").splitlines()):
            words = shlex.split(line, comments=True)
            while words and ENV_ASSIGNMENT.match(words[0]):
                words = words[1:]
            for command in " ".join(shlex.quote(w) for w in words).split(" && "):
                words = shlex.split(command)
                if words[:1] == ["midbench"]:
                    commands.append((f"{page}:{int(start) + offset + 1}", words[1:]))
    return commands


def reference_commands() -> list[tuple[str, list[str]]]:
    """The pages' commands on reference results alone (not those that make them from a user's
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
    """Made-up reference results of ``task`` as the scoring page makes them (`merge-results --out`): every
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


def test_the_pages_have_snippets_to_check():
    assert len(code_blocks("python", [README])) >= 1 and len(code_blocks("python")) >= 3
    assert len(midbench_commands()) >= 30 and _tour()


def _by_place(items: list[tuple[str, object]]) -> list:
    """Parameters named by the page and line they come from."""
    return [pytest.param(where, item, id=where) for where, item in items]


@pytest.mark.parametrize("where, arguments", _by_place(midbench_commands()))
def test_every_command_of_the_pages_parses(where, arguments):
    try:
        parse(arguments)
    except click.ClickException as error:
        pytest.fail(f"{where}: midbench {' '.join(arguments)}: {error.format_message()}")


@pytest.mark.parametrize("task", sorted(TASKS))
def test_the_readmes_commands_on_the_reference_results_run_on_every_task(task, tmp_path, monkeypatch):
    assert len(reference_commands()) >= 2
    monkeypatch.chdir(tmp_path)  # where the reference results are, and rr.png lands
    _reference_results(tmp_path / REFERENCE.split("/")[0], task)
    for where, arguments in reference_commands():
        words = _on_task(arguments, task)
        result = CliRunner().invoke(main, words)
        assert result.exit_code == 0, f"{where} on {task}: {result.output}"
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
    for where, words in reference_commands():
        patterns = [w for w in words if w.startswith(REFERENCE)]
        assert patterns and all(fnmatch.fnmatch(path, pattern) for pattern in patterns for path in made), where


@pytest.mark.parametrize("where, text", _by_place(code_blocks("python")))
def test_every_python_block_of_the_pages_runs(where, text, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # what a snippet saves lands here
    namespace = {}
    exec(compile(text, f"{where} (a Python block)", "exec"), namespace)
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
    """The sets the features page prints for Taskonomy's affinities (its table) and for the shipped
    bank's matrix (the agents' sets) are what `midbench select-features` picks, with its distances."""
    text = " ".join((ROOT / "docs" / "features.md").read_text().split())
    names, delta = _selected(k, "taskonomy")
    assert f"| {k} | {names} ({delta:.3f}) |" in text
    names, delta = _selected(k, "midbench")
    assert re.search(rf"k = {k} {re.escape(names)} \((covering distance )?{delta:.3f}\b", text)


def _tour() -> list[str]:
    """The README's tour: the lines of its shell block that starts with `midbench demo`, comments
    dropped."""
    blocks = [text for _, text in code_blocks("bash", [README]) if text.startswith(TOUR_FIRST_COMMAND)]
    assert len(blocks) == 1, "the README has one tour block, starting with `midbench demo`"
    return [line.split("  #")[0].strip() for line in blocks[0].splitlines() if line.strip()]


@pytest.mark.slow
def test_the_readmes_tour_runs_from_start_to_end(tmp_path):
    """Each line run by the shell, in a directory that has the repository root's examples, with
    TOKEN replaced by the token `add-user` printed; what it writes is what it promises."""
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    token = None
    for line in _tour():
        assert token or "TOKEN" not in line, f"{line}: TOKEN used before `add-user` printed it"
        done = subprocess.run(["bash", "-c", line.replace("TOKEN", token or "")], cwd=tmp_path, capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, f"{line}\n{done.stdout}\n{done.stderr}"
        if shlex.split(line)[1:3] == ["leaderboard", "add-user"]:
            token = re.search(r"token (\S+)", done.stdout).group(1)
    assert len(list((tmp_path / "midbench-demo").glob("*.png"))) == len(TASKS)
    assert {p.name for p in (tmp_path / "results").iterdir()} == {"scripted_MidPlan_val.json",
                                                                 "uniform_random_MidPlan_val.json"}
    assert (tmp_path / "bars.png").stat().st_size > 10_000
    assert ">scripted</a>" in (tmp_path / "site" / "boards" / "MidPlan-val.html").read_text()


def test_the_docs_site_builds_with_warnings_as_errors(tmp_path):
    """MkDocs in strict mode: every page in the nav, every link and anchor between pages found."""
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, capture_output=True, text=True, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "site" / "environments" / "index.html").is_file()


def test_the_readme_is_a_front_door_whose_links_lead_somewhere():
    text = README.read_text()
    assert len(text.encode()) <= README_LIMIT
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    assert targets and all((ROOT / target).exists() for target in targets), targets
    linked = {Path(t).name for t in targets if t.startswith("docs/")}
    assert linked == {p.name for p in (ROOT / "docs").glob("*.md")} - {"index.md"}
