"""Commands that show the benchmark: ``demo``, ``gallery`` and ``bench-frames``."""

from __future__ import annotations

import json
from pathlib import Path

import click

from midbench.envs.buildings import DATA_SPLITS, RL_SPLITS

from . import ENV_IDS
from .cli_options import SEED, comma_list

SPLIT_CHOICE = click.Choice(RL_SPLITS)
VIEW_SPLIT_CHOICE = click.Choice(DATA_SPLITS)
FILTER_OPTION = click.option("--texture-filter", type=click.Choice(["benchmark", "nearest", "mipmap"]),
                             default="benchmark", show_default=True,
                             help="The rasteriser's texture filter: the benchmark's, or another to compare.")


def _texture_filter(choice: str) -> str:
    from midbench.envs.simulator import TEXTURE_FILTER

    return TEXTURE_FILTER if choice == "benchmark" else choice


@click.command()
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("midbench-demo"),
              show_default=True, help="Directory for the pictures.")
@click.option("--steps", type=click.IntRange(1), default=200, show_default=True, help="Steps per environment.")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--split", type=SPLIT_CHOICE, default="train", show_default=True)
@click.option("--resolution", type=click.IntRange(16, 512), default=256, show_default=True,
              help="Of the first-person view (the benchmark's observations are 64 by default).")
def demo(out: Path, steps: int, seed: int, split: str, resolution: int):
    """A short random-agent episode in each environment: prints its return, saves a picture (the
    top-down map with start, path and target beside the first-person view)."""
    import gymnasium as gym
    from PIL import Image

    out.mkdir(parents=True, exist_ok=True)
    for env_id in ENV_IDS:
        env = gym.make(f"midbench:{env_id}", split=split, render_mode="rgb_array", resolution=resolution)
        env.action_space.seed(seed)
        _, info = env.reset(seed=seed)
        total, length, done = 0.0, 0, False
        while length < steps and not done:
            _, reward, terminated, truncated, info = env.step(env.action_space.sample())
            total, length, done = total + reward, length + 1, terminated or truncated
        picture = out / f"{env_id}.png"
        Image.fromarray(env.render()).save(picture)
        env.close()
        extra = {k: info[k] for k in ("success", "spl", "coverage_cells", "coverage_m2") if k in info}
        click.echo(f"{env_id:14s} building {info['building']:15s} steps {length:4d}  return {total:8.3f}  "
                   f"collisions {info['collisions']:3d}  {extra}  -> {picture}")


@click.command()
@click.option("--split", type=VIEW_SPLIT_CHOICE, default="train", show_default=True)
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="The PNG to write.")
@click.option("--count", type=click.IntRange(1, 1024), default=48, show_default=True, help="Views on the sheet.")
@click.option("--resolution", type=click.IntRange(16, 512), default=64, show_default=True,
              help="Rendering resolution of each view.")
@click.option("--columns", type=click.IntRange(1), default=8, show_default=True)
@click.option("--cell", type=click.IntRange(16, 512), default=128, show_default=True,
              help="Pixels per view on the sheet.")
@click.option("--seed", type=SEED, default=0, show_default=True)
@FILTER_OPTION
def gallery(split, out, count, resolution, columns, cell, seed, texture_filter):
    """A contact sheet of random first-person views of a split (poses uniform over the floor)."""
    from .gallery import contact_sheet, random_views

    frames, _ = random_views(split, count, resolution, seed, progress=True,
                             texture_filter=_texture_filter(texture_filter))
    out.parent.mkdir(parents=True, exist_ok=True)
    contact_sheet(frames, columns, cell).save(out)
    click.echo(f"{count} {split} views at {resolution}x{resolution} -> {out}")


@click.command("bench-frames")
@click.option("--splits", "split_names", default="train,val,test,vision", show_default=True)
@click.option("--views", type=click.IntRange(1), default=256, show_default=True, help="Random views per split.")
@click.option("--resolution", type=click.IntRange(16, 512), default=64, show_default=True)
@click.option("--seed", type=SEED, default=0, show_default=True)
@FILTER_OPTION
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write the figures here.")
def bench_frames(split_names, views, resolution, seed, texture_filter, json_path):
    """How natural and how stable the frames are: median HSV saturation of every pixel of random
    views, and shimmer (mean absolute pixel change between two renders 1 cm apart sideways)."""
    from .gallery import frame_statistics

    names = comma_list(split_names)
    bad = [s for s in names if s not in VIEW_SPLIT_CHOICE.choices]
    if bad or not names:
        raise click.BadParameter(f"{bad or split_names!r} not allowed; allowed: {', '.join(DATA_SPLITS)}",
                                 param_hint="--splits")
    chosen = _texture_filter(texture_filter)
    rows = [frame_statistics(split, views, resolution, seed, progress=True, texture_filter=chosen) for split in names]
    for r in rows:
        click.echo(f"{r['split']:5s} {r['views']} views at {r['resolution']}x{r['resolution']}, {chosen} textures: "
                   f"median saturation "
                   f"{r['median_saturation']:.3f}, shimmer {r['shimmer']:.2f} (mean |change| of a pixel, 0-255, "
                   "for 1 cm sideways)")
    if json_path:
        json_path.write_text(json.dumps(rows, indent=1) + "\n")


COMMANDS = (demo, gallery, bench_frames)
