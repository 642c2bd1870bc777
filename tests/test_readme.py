"""The README's snippets, extracted from the README itself so it cannot drift: every Python block
runs, and every `midbench ...` command of a shell block parses against the real command line
(command names, options, choices and types), without running it."""

import re
import shlex
import textwrap
import warnings
from pathlib import Path

import click
import pytest

from midbench.cli import main

README = Path(__file__).resolve().parents[1] / "README.md"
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
