"""The command line, run for real (click's runner in-process, and the installed script)."""

import json
import shutil
import subprocess
import sys

import click
import pytest
from click.testing import CliRunner
from PIL import Image

from midbench.cli import main
from midbench.envs.topdown import HEIGHT, LEGEND_HEIGHT


def test_demo_prints_returns_and_writes_pictures(tmp_path):
    result = CliRunner().invoke(main, ["demo", "--out", str(tmp_path), "--steps", "30", "--seed", "1"])
    assert result.exit_code == 0, result.output
    for env_id in ("MidNav-v0", "MidExplore-v0", "MidPlan-v0"):
        assert env_id in result.output
        picture = Image.open(tmp_path / f"{env_id}.png")
        assert picture.height == HEIGHT + LEGEND_HEIGHT and picture.width > 400  # the legend's strip below
    assert result.output.count("  return ") == 3


def test_bench_writes_a_table_and_json(tmp_path):
    out = tmp_path / "bench.json"
    result = CliRunner().invoke(main, ["bench", "--envs", "MidNav-v0", "--resolutions", "16", "--steps", "40",
                                       "--repeats", "1", "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "| MidNav-v0 | 16x16 |" in result.output
    data = json.loads(out.read_text())
    modes = {row["mode"]: row["median"] for row in data["steps_per_second"]}
    assert modes["single"] > 0 and modes["sync"] > 0 and modes["async"] > 0
    parts = data["profile_us"]["MidNav-v0"]
    assert set(parts) == {"render", "collisions", "reward", "side", "other", "step"} and parts["render"] > 0


def test_bench_refuses_unknown_envs():
    result = CliRunner().invoke(main, ["bench", "--envs", "MidFly-v0"])
    assert result.exit_code == 2 and "MidFly-v0" in result.output and "allowed: MidNav-v0" in result.output


def test_splits_lists_every_task_and_split():
    result = CliRunner().invoke(main, ["splits"])
    assert result.exit_code == 0
    assert result.output.count(" buildings ") == 10 and "nav_test_09" in result.output  # 9 task splits, vision
    assert "vision (feature bank frames only, no episodes): 128 buildings" in result.output


def test_console_script_is_installed():
    exe = shutil.which("midbench")
    assert exe, "the midbench console script is not on PATH"
    assert "make-splits" in subprocess.run([exe, "--help"], capture_output=True, text=True, check=True).stdout


def test_features_cards_table(tmp_path):
    card = {"feature": "normal", "target": "dense", "score": "L1", "val_error": 0.2, "random_projection_val_error": 0.3,
            "random_projection_val_range": [0.29, 0.31], "random_projection": [{}, {}, {}],
            "beats_random_projection": True, "train_error": 0.1, "kept_step": 900,
            "data": {"learn": {"split": "vision", "frames": 40000, "buildings": 112}},
            "architecture": {"parameters": 64760, "receptive_field_px": 122, "input": "RGB 64 x 64",
                             "output": "8 x 16 x 16"}}
    (tmp_path / "normal.json").write_text(json.dumps(card))
    result = CliRunner().invoke(main, ["features", "cards", "--bank", str(tmp_path)])
    assert result.exit_code == 0
    assert "learn: 40,000 frames of 112 vision-split buildings" in result.output
    assert "encoder: 64,760 parameters, receptive field 122 pixels" in result.output
    assert "| normal | L1 | 0.1000 | 0.2000 | 0.3000 (0.2900-0.3100, 3 seeds) | 900 | yes |" in result.output
    assert "| depth_zbuffer | (not trained) |" in result.output


def test_features_train_refuses_unknown_features(tmp_path):
    result = CliRunner().invoke(main, ["features", "train", "--out", str(tmp_path), "--features", "normal,xray"])
    assert result.exit_code == 2 and "feature 'xray' is not in the bank" in result.output


def test_commands_do_not_print_pybullet_banner(tmp_path):
    exe = shutil.which("midbench")
    done = subprocess.run([exe, "leaderboard", "add-user", "--db", str(tmp_path / "b.sqlite"), "bob"],
                          capture_output=True, text=True, check=True)
    assert "user bob: token" in done.stdout
    assert "pybullet build time" not in done.stdout + done.stderr


def test_submit_names_a_missing_scheme(tmp_path):
    results = tmp_path / "r.json"
    results.write_text("{}")
    result = CliRunner().invoke(main, ["submit", str(results), "--server", "127.0.0.1:8000", "--token", "t"])
    assert result.exit_code == 2 and "has no scheme" in result.output and "http://127.0.0.1:8000" in result.output


def test_the_results_layer_the_cli_and_the_leaderboard_import_without_the_simulator_or_pyplot():
    """What a command or the server does not use, it does not import: each costs start-up time (the
    simulator's meshes half a second, pyplot as much) in every `midbench` command and server start."""
    code = ("import sys, midbench.results, midbench.compare, midbench.cli, midbench.leaderboard.server; "
            "print(sorted(m for m in ('pybullet', 'trimesh', 'numba', 'torch', 'matplotlib.pyplot') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


@pytest.mark.slow
def test_features_readouts_on_test_buildings_end_to_end(tmp_path):
    import torch

    from midbench.features import FEATURES
    from midbench.features.networks import Encoder

    for k, name in enumerate(FEATURES):
        torch.manual_seed(k)
        torch.save(Encoder().state_dict(), tmp_path / f"{name}.pt")
    out = tmp_path / "readouts.json"
    result = CliRunner().invoke(main, ["features", "readouts", "--bank", str(tmp_path), "--frames", str(tmp_path / "f"),
                                       "--readout-frames", "12", "--score-frames", "6", "--controls", "2",
                                       "--readout-steps", "2", "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "linear readouts on 6 frames of the test buildings" in result.output and "| normal | L1 |" in result.output
    figures = json.loads(out.read_text())["features"]
    assert set(figures) == set(FEATURES) and all(len(f["controls"]) == 2 for f in figures.values())
    assert (tmp_path / "f" / "frames_test_6_0.npz").is_file() and (tmp_path / "f" / "frames_learn_12_1.npz").is_file()


def test_cli_options_mirror_the_objects_they_stand_for():
    """Where the CLI cannot import the object (it would load scipy or torch at start) it repeats a
    value; these must not drift."""
    import inspect

    from midbench import scoring
    from midbench.compare import compare_task

    options = {p.name: p for p in main.commands["compare"].params}
    defaults = inspect.signature(compare_task).parameters
    for name in ("control", "calibrate", "q", "test"):
        assert options[name].default == defaults[name].default, name
    assert tuple(options["test"].type.choices) == scoring.TESTS


def _commands_with_a_seed(group=main, path=()):
    for name, command in group.commands.items():
        if isinstance(command, click.Group):
            yield from _commands_with_a_seed(command, (*path, name))
        elif any(p.name == "seed" and isinstance(p, click.Option) for p in command.params):
            yield (*path, name)


@pytest.mark.parametrize("command", list(_commands_with_a_seed()), ids=" ".join)
def test_every_seed_option_refuses_a_negative_seed_before_anything_runs(command, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # where a command that let the seed through would write
    result = CliRunner().invoke(main, [*command, "--seed", "-1"])
    assert result.exit_code == 2 and "'--seed': -1 is not in the range x>=0" in result.output, result.output


def test_a_zoo_files_negative_seed_is_refused(tmp_path):
    zoo = tmp_path / "zoo.yaml"
    zoo.write_text(json.dumps({"frames": 256, "tasks": ["MidPlan"], "agents": ["scratch"], "seeds": [0, -1]}))
    result = CliRunner().invoke(main, ["sweep", str(zoo), "--dry-run"])
    assert result.exit_code == 1 and "seed must be 0 or more, not -1" in result.output
