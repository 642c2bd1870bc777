"""The layers' import direction (docs/contributing.md, "Architecture"), read from the source's import statements.

envs (the environments) import nothing else of MidBench; features (the bank) only envs and the
shared helpers; the harness (results, scoring, evaluation, pictures) never the zoo, the leaderboard
or the CLI; the zoo and the leaderboard never each other; only the CLI imports the CLI. Imports
under ``if TYPE_CHECKING:`` are types only and are not counted.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DIRECTORIES = {"midbench": "midbench", "envs": "midbench.envs", "baselines": "midbench.baselines",
               "leaderboard": "midbench.leaderboard"}
HARNESS = ("midbench.agents", "midbench.bench", "midbench.compare", "midbench.evaluate", "midbench.gallery",
           "midbench.plots", "midbench.precision", "midbench.results", "midbench.sandbox", "midbench.sandbox_host",
           "midbench.scoring")
CLI = ("midbench.cli",)  # with cli_baselines, cli_scoring, ... (prefix match below)

# (layer, what it must never import)
RULES = [
    ("midbench.envs", ("midbench.features", "midbench.baselines", "midbench.leaderboard", *HARNESS, *CLI)),
    ("midbench.features", ("midbench.baselines", "midbench.leaderboard", "midbench.agents", "midbench.bench",
                           "midbench.compare", "midbench.evaluate", "midbench.plots", "midbench.results",
                           "midbench.scoring", *CLI)),
    *[(module, ("midbench.baselines", "midbench.leaderboard", *CLI)) for module in HARNESS],
    ("midbench.baselines", ("midbench.leaderboard", *CLI)),
    ("midbench.leaderboard", ("midbench.baselines", *CLI)),
]


def _modules():
    """(dotted name, file, is a package) of every MidBench source file."""
    for directory, package in DIRECTORIES.items():
        for path in sorted((ROOT / directory).rglob("*.py")):
            parts = [p for p in path.relative_to(ROOT / directory).with_suffix("").parts if p != "__init__"]
            yield ".".join([package, *parts]), path, path.name == "__init__.py"


MODULES = {name: path for name, path, _ in _modules()}


def _imports(name: str, path: Path, is_package: bool) -> set[str]:
    """The MidBench modules ``path`` imports, relative imports resolved, ``from pkg import module`` included."""
    package = name if is_package else name.rsplit(".", 1)[0]
    found: set[str] = set()

    def visit(node):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                continue
            if isinstance(child, ast.Import):
                found.update(alias.name for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - child.level + 1]
                    module = ".".join(base + ([child.module] if child.module else []))
                else:
                    module = child.module or ""
                found.add(module)
                found.update(f"{module}.{a.name}" for a in child.names if f"{module}.{a.name}" in MODULES)
            visit(child)

    visit(ast.parse(path.read_text()))
    return {m for m in found if m == "midbench" or m.startswith("midbench.")}


def _inside(module: str, layer: str) -> bool:
    if layer in CLI:  # midbench.cli, midbench.cli_scoring, ...
        parts = module.split(".")
        return len(parts) == 2 and parts[0] == "midbench" and parts[1].startswith("cli")
    return module == layer or module.startswith(layer + ".")


def test_the_scan_sees_every_layer():
    layers = {layer for layer, _ in RULES}
    assert all(any(_inside(name, layer) for name in MODULES) for layer in layers)
    evaluate = _imports("midbench.evaluate", MODULES["midbench.evaluate"], False)
    assert "midbench.agents" in evaluate and "midbench.results" in evaluate  # relative imports resolved


@pytest.mark.parametrize("layer, forbidden", RULES, ids=[layer for layer, _ in RULES])
def test_imports_point_down_the_layers(layer, forbidden):
    wrong = []
    for name, path, is_package in _modules():
        if not _inside(name, layer):
            continue
        for module in _imports(name, path, is_package):
            if any(_inside(module, f) for f in forbidden):
                wrong.append(f"{path.relative_to(ROOT)} imports {module}")
    assert not wrong, "\n".join(wrong)


def _directory(module: str) -> str:
    """The source directory a module lives in: midbench/ (with features/), envs/, baselines/ or leaderboard/."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ("envs", "baselines", "leaderboard") else "midbench"


# Agent files the package ships: the harness loads them by path, not as modules of their package, so
# they import MidBench as an agent author does.
AGENT_FILES = {"midbench.baselines.reference_agent"}


def test_internal_imports_are_spelled_one_way():
    """Relative inside a source directory, ``midbench.<package>`` from another one (and from the
    agent files the package ships)."""
    wrong = []
    for name, path, is_package in _modules():
        if name in AGENT_FILES:
            continue
        package = name if is_package else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if not module.startswith("midbench"):
                continue
            target = next((f"{module}.{a.name}" for a in node.names if f"{module}.{a.name}" in MODULES), module)
            same = _directory(target) == _directory(name)
            if same != bool(node.level):
                wrong.append(f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)}")
    assert not wrong, "\n".join(wrong)
