"""Pictures of the benchmark: the demo at a readable size, contact sheets of a split, and the frame
statistics (saturation, shimmer) that a change of materials or image formation must move."""

import json

import numpy as np
from click.testing import CliRunner
from PIL import Image

from midbench.cli import main
from midbench.envs.topdown import HEIGHT
from midbench.gallery import contact_sheet, frame_statistics, random_views, saturation


def test_random_views_are_seeded_and_spread_over_the_split():
    a, shifted = random_views("val", 6, 32, seed=3, shifted=True)
    b, _ = random_views("val", 6, 32, seed=3)
    assert a.shape == (6, 32, 32, 3) and a.dtype == np.uint8 and shifted.shape == a.shape
    assert np.array_equal(a, b)
    assert not np.array_equal(a, random_views("val", 6, 32, seed=4)[0])
    assert 0 < np.abs(a.astype(int) - shifted.astype(int)).mean() < 40  # 1 cm moves a few pixels' colour


def test_saturation_is_hsv_saturation():
    pixels = np.array([[[255, 0, 0], [128, 128, 128], [0, 0, 0], [200, 100, 50]]], np.uint8)
    assert np.allclose(saturation(pixels), [[1.0, 0.0, 0.0, 0.75]])


def test_frame_statistics_and_the_command(tmp_path):
    stats = frame_statistics("train", views=4, resolution=32)
    assert 0 <= stats["median_saturation"] <= 1 and stats["shimmer"] > 0
    out = tmp_path / "frames.json"
    result = CliRunner().invoke(main, ["bench-frames", "--splits", "train", "--views", "4", "--resolution", "32",
                                       "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "median saturation" in result.output and json.loads(out.read_text())[0]["views"] == 4
    bad = CliRunner().invoke(main, ["bench-frames", "--splits", "train,holdout"])
    assert bad.exit_code != 0 and "allowed: train, val, test, vision" in bad.output


def test_gallery_writes_a_contact_sheet(tmp_path):
    frames = np.zeros((5, 16, 16, 3), np.uint8)
    assert contact_sheet(frames, columns=2, cell=32, gap=2).size == (66, 3 * 34 - 2)
    out = tmp_path / "sheet.png"
    result = CliRunner().invoke(main, ["gallery", "--split", "test", "--count", "6", "--columns", "3", "--cell", "40",
                                       "--resolution", "32", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert Image.open(out).size == (3 * 42 - 2, 2 * 42 - 2)


def test_demo_renders_the_first_person_view_at_its_resolution(tmp_path):
    result = CliRunner().invoke(main, ["demo", "--steps", "3", "--out", str(tmp_path), "--resolution", "128"])
    assert result.exit_code == 0, result.output
    picture = np.asarray(Image.open(tmp_path / "MidNav-v0.png"))
    view = picture[:HEIGHT, -HEIGHT:]  # the legend's strip below left out
    assert view.shape[0] == HEIGHT and not np.array_equal(view[1::4], view[2::4])  # 128 rendered, not 64 blown up
