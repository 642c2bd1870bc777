"""The max-coverage selector against brute force, on random instances and on Taskonomy's affinities."""

import json
import re

import numpy as np
import pytest
from click.testing import CliRunner

from midbench.cli import main
from midbench.features import FEATURES
from midbench.features import affinity as affinities
from midbench.features.affinity import Transfer
from midbench.features.selection import brute_force_delta, select


def _random_instance(seed, n=7, multi=False):
    rng = np.random.default_rng(seed)
    names = [f"f{i}" for i in range(n)]
    transfers = [Transfer((t,), t, 0.0) for t in names]
    transfers += [Transfer((s,), t, round(float(rng.random()), 2)) for s in names for t in names if s != t]
    if multi:
        for _ in range(10):
            sources = tuple(sorted(rng.choice(names, size=2, replace=False)))
            target = str(rng.choice([t for t in names if t not in sources]))
            transfers.append(Transfer(sources, target, round(float(rng.random() * 0.5), 2)))
    return names, transfers


def _check_valid(selection, transfers, targets, k):
    assert 1 <= len(selection.features) <= k
    for t in targets:
        edge = selection.cover[t]
        assert edge in transfers and edge.target == t and set(edge.sources) <= set(selection.features)
    assert selection.delta == max(e.distance for e in selection.cover.values())


@pytest.mark.parametrize("multi", [False, True])
@pytest.mark.parametrize("seed", range(12))
def test_matches_brute_force_on_random_instances(seed, multi):
    names, transfers = _random_instance(seed, multi=multi)
    for k in (1, 2, 3):
        selection = select(transfers, names, names, k)
        _check_valid(selection, transfers, names, k)
        assert selection.delta == pytest.approx(brute_force_delta(transfers, names, names, k))


def test_multi_source_transfers_can_beat_single_features():
    names = ["a", "b", "c"]
    transfers = [Transfer((t,), t, 0.0) for t in names]
    transfers += [Transfer((s,), t, 0.9) for s in names for t in names if s != t]
    transfers.append(Transfer(("a", "b"), "c", 0.1))  # a and b together serve c well
    chosen = select(transfers, names, names, 2)
    assert set(chosen.features) == {"a", "b"} and chosen.delta == pytest.approx(0.1)
    assert chosen.cover["c"].sources == ("a", "b")


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_taskonomy_cover_is_optimal(k):
    aff = affinities.taskonomy()
    transfers = aff.transfers()
    chosen = select(transfers, aff.sources, aff.targets, k)
    _check_valid(chosen, transfers, aff.targets, k)
    assert chosen.delta == pytest.approx(brute_force_delta(transfers, aff.sources, aff.targets, k))
    assert set(chosen.features) <= set(FEATURES)


def test_taskonomy_names_and_coverage():
    aff = affinities.taskonomy()
    assert len(aff.sources) == 19 and "class_scene" not in aff.sources
    assert set(aff.sources) - set(aff.targets) == {"inpainting", "jigsaw"}
    # the best single encoder for a target is at distance 0, every distance is in [0, 1]
    distances = np.array([e.distance for e in aff.transfers()])
    assert distances.min() == 0 and distances.max() <= 1


def _write_matrix(path, names, values):
    lines = ["\t".join(["source"] + names)]
    lines += ["\t".join([n] + [str(v) for v in row]) for n, row in zip(names, values, strict=True)]
    path.write_text("\n".join(lines) + "\n")


def test_affinity_file_and_cli_json(tmp_path):
    names = ["normal", "depth_zbuffer", "edge_texture", "segment_semantic"]
    values = np.array([[1.0, 0.8, 0.2, 0.3], [0.7, 1.0, 0.2, 0.3], [0.1, 0.1, 1.0, 0.6], [0.2, 0.2, 0.5, 1.0]])
    path = tmp_path / "aff.tsv"
    _write_matrix(path, names, values)
    result = CliRunner().invoke(main, ["select-features", "--k", "2", "--affinity", str(path), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert len(data["features"]) == 2 and data["delta"] == pytest.approx(1 - 0.6)
    assert data["cover"]["depth_zbuffer"]["sources"] in (["normal"], ["depth_zbuffer"])


def test_cli_prints_the_set_and_who_covers_whom():
    result = CliRunner().invoke(main, ["select-features", "--k", "3"])
    assert result.exit_code == 0, result.output
    assert "max-coverage set (k = 3, affinity taskonomy)" in result.output
    assert "covering distance delta" in result.output and "class_scene" in result.output
    assert result.output.count("\n") >= 3 + 17
    assert "hard-codes for k = 3: edge_texture, reshading, curvature" in result.output


@pytest.mark.parametrize("content,message", [
    ("source\tnormal\tdepth_zbuffer\nnormal\t1\t0.5\n", "must be square"),
    ("source\tnormal\tdepth_zbuffer\nnormal\t1\t0.5\ndepth_zbuffer\tnan\t1\n", "NaN"),
    ("source\tnormal\tflying\nnormal\t1\t0.5\nflying\t0.5\t1\n", r"unknown features \['flying'\]"),
    ("source\tnormal\tdepth_zbuffer\nnormal\t1\tabc\ndepth_zbuffer\t0.5\t1\n", "not a number"),
    ("source\tnormal\tdepth_zbuffer\nnormal\t1\ndepth_zbuffer\t0.5\t1\n", "row 2 has 1 values"),
])
def test_bad_affinity_files(tmp_path, content, message):
    path = tmp_path / "bad.tsv"
    path.write_text(content)
    result = CliRunner().invoke(main, ["select-features", "--k", "1", "--affinity", str(path)])
    assert result.exit_code == 2 and re.search(message, " ".join(result.output.split()))


@pytest.mark.parametrize("args,message", [
    (["--k", "0"], "allowed: an integer of at least 1"),
    (["--k", "2", "--affinity", "/no/such.tsv"], "does not exist"),
])
def test_bad_cli_arguments(args, message):
    result = CliRunner().invoke(main, ["select-features", *args])
    assert result.exit_code == 2 and message in result.output


def test_bad_multi_source_file(tmp_path):
    path = tmp_path / "multi.json"
    path.write_text(json.dumps([{"sources": ["normal", "telepathy"], "target": "curvature", "affinity": 0.1}]))
    result = CliRunner().invoke(main, ["select-features", "--k", "2", "--multi-source", str(path)])
    assert result.exit_code == 2 and "telepathy" in result.output
    with pytest.raises(ValueError, match="at least 1"):
        select([], [], [], 0)


def test_select_on_the_shipped_midbench_matrix():
    result = CliRunner().invoke(main, ["select-features", "--k", "2", "--affinity", "midbench", "--json"])
    assert result.exit_code == 0, result.output
    chosen = json.loads(result.output)
    assert 1 <= len(chosen["features"]) <= 2 and chosen["affinity"] == "midbench_transfer.tsv"
