"""The ``midbench`` command line."""

from __future__ import annotations

import filecmp
import json
import tempfile
from pathlib import Path

import click

from . import ENV_IDS
from .cli_options import SEED, SPLIT_CHOICE, TASK_CHOICE, comma_list, option_group
from .features.recipe import Recipe
from .precision import PRECISIONS

_RECIPE = Recipe()  # the defaults of `midbench features train`


@click.group()
@click.version_option(package_name="midbench")
def main():
    """MidBench: mid-level visual representations for visuomotor policies."""


@main.command()
@click.option("--envs", "env_ids", default=",".join(ENV_IDS), show_default=True, help="Comma-separated env ids.")
@click.option("--resolutions", default="64,128", show_default=True, help="Comma-separated resolutions.")
@click.option("--steps", type=click.IntRange(10), default=2000, show_default=True, help="Steps per measurement.")
@click.option("--repeats", type=click.IntRange(1), default=3, show_default=True,
              help="Repeats; the median is reported.")
@click.option("--workers", type=click.IntRange(1), default=2, show_default=True,
              help="Sub-envs of the make_vec columns.")
@click.option("--profile/--no-profile", default=True, show_default=True, help="Also time the parts of a step.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write the results here.")
@click.option("--renderer", type=click.Choice(["raster", "tiny"]), default="raster", show_default=True,
              help="raster (the benchmark's) or tiny (pybullet's TinyRenderer), for comparison.")
def bench(env_ids, resolutions, steps, repeats, workers, profile, json_path, renderer):
    """Steps per second of each environment (env steps, all sub-envs counted): one env in one
    process, make_vec sync with N envs, and make_vec async with N worker processes. Medians of
    repeats; each step is a uniformly random action, resetting as episodes end."""
    from .bench import profile_step, steps_per_second, table

    ids = comma_list(env_ids)
    unknown = [e for e in ids if e not in ENV_IDS]
    if unknown:
        raise click.BadParameter(f"{unknown} not allowed; allowed: {', '.join(ENV_IDS)}", param_hint="--envs")
    try:
        sizes = [int(r) for r in resolutions.split(",")]
    except ValueError:
        raise click.BadParameter(f"{resolutions!r} is not a list of integers", param_hint="--resolutions") from None
    rows = steps_per_second(ids, sizes, steps, repeats, workers, renderer)
    click.echo(table(rows, workers))
    result = {"steps_per_second": rows}
    if profile:
        parts = profile_step(ids, sizes[0], steps, renderer=renderer)
        click.echo("\nWhere one-process step time goes (mean microseconds per step):")
        for env_id, timing in parts.items():
            click.echo(f"  {env_id:14s} " + "  ".join(f"{k} {v:7.1f}" for k, v in timing.items()))
        result["profile_us"] = parts
    if json_path:
        json_path.write_text(json.dumps(result, indent=1) + "\n")


@main.command("make-splits")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              help="Write the data here (default: a temporary directory).")
@click.option("--check", is_flag=True, help="Compare the result with the shipped data; exit 1 on any difference.")
def make_splits(out: Path | None, check: bool):
    """Regenerate the frozen benchmark data (textures, buildings, episodes, manifest)."""
    from midbench.envs.buildings import data_path, sha256_file
    from midbench.envs.freeze import freeze

    with tempfile.TemporaryDirectory() as scratch:
        target = out or Path(scratch) / "data"
        freeze(target, log=click.echo)
        click.echo(f"manifest SHA-256 {sha256_file(target / 'splits.json')}  ({target})")
        if check:
            differences = _tree_differences(target, data_path())
            for line in differences:
                click.echo(f"differs: {line}")
            if differences:
                raise SystemExit(1)
            click.echo("identical to the shipped data")


def _tree_differences(a: Path, b: Path) -> list[str]:
    files_a = {p.relative_to(a) for p in a.rglob("*") if p.is_file()}
    files_b = {p.relative_to(b) for p in b.rglob("*") if p.is_file()}
    differ = [str(p) for p in sorted(files_a ^ files_b)]
    differ += [str(p) for p in sorted(files_a & files_b) if not filecmp.cmp(a / p, b / p, shallow=False)]
    return differ


@main.command()
def splits():
    """The frozen splits: buildings per task and split, their areas and the split hashes."""
    from midbench.envs import splits as frozen

    manifest = frozen.manifest()
    click.echo(f"benchmark version {manifest['benchmark_version']}")
    for task in frozen.TASKS:
        for split in frozen.SPLITS:
            names = frozen.buildings(task, split)
            area = sum(manifest["buildings"][n]["area_m2"] for n in names)
            click.echo(f"{task:10s} {split:5s} {len(names):2d} buildings {area:7.1f} m^2  "
                       f"hash {frozen.split_hash(task, split)[:16]}  {', '.join(names)}")
    vision = frozen.vision_buildings()
    area = sum(manifest["buildings"][n]["area_m2"] for n in vision)
    click.echo(f"vision (feature bank frames only, no episodes): {len(vision)} buildings {area:.1f} m^2  "
               f"{vision[0]} ... {vision[-1]}")


@main.group()
def features():
    """The feature bank: train the encoders, print their cards, measure their transfer matrix and
    their readouts on unseen buildings, time them."""


@features.command("train")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("bank"), show_default=True,
              help="Weights, cards, checkpoints and the frame cache go here.")
@click.option("--features", "names", default="all", show_default=True, help="Comma-separated features, or all.")
@click.option("--steps", type=click.IntRange(1), default=_RECIPE.steps, show_default=True)
@click.option("--learn-frames", type=click.IntRange(1), default=_RECIPE.learn_frames, show_default=True,
              help="Frames of the vision split's learning buildings the encoders train on.")
@click.option("--select-frames", type=click.IntRange(1), default=_RECIPE.select_frames, show_default=True,
              help="Frames of the vision split's held-out buildings that choose the training step kept.")
@click.option("--val-frames", type=click.IntRange(1), default=_RECIPE.val_frames, show_default=True,
              help="Val-building frames the cards' scores come from.")
@click.option("--controls", type=click.IntRange(1), default=_RECIPE.controls, show_default=True,
              help="Random-projection seeds each feature is compared with.")
@click.option("--precision", type=click.Choice(PRECISIONS), default=_RECIPE.precision, show_default=True,
              help="Autocast of encoders and heads while training (weights stay float32).")
@click.option("--seed", type=SEED, default=0, show_default=True)
def features_train(out, names, steps, learn_frames, select_frames, val_frames, controls, precision, seed):
    """Train the bank's encoders on vision-split renders (seeded, resumable: finished features are skipped)."""
    import torch

    from .features import FEATURES, check_feature
    from .features.train import train_bank

    try:
        chosen = list(FEATURES) if names == "all" else [check_feature(n.strip()) for n in names.split(",")]
    except ValueError as error:
        raise click.BadParameter(str(error), param_hint="--features") from None
    torch.set_num_threads(max(1, torch.get_num_threads()))
    recipe = Recipe(steps=steps, learn_frames=learn_frames, select_frames=select_frames, val_frames=val_frames,
                    controls=controls, precision=precision, seed=seed)
    for card in train_bank(chosen, recipe, out):
        verdict = "beats" if card["beats_random_projection"] else "does NOT beat"
        low, high = card["random_projection_val_range"]
        click.echo(f"{card['feature']:18s} val {card['score']} {card['val_error']:.4f}  random projection "
                   f"{low:.4f}-{high:.4f} ({controls} seeds)  {verdict} them")


def _bank_and_controls(bank_dir, seed: int, controls: int):
    """The bank of ``bank_dir`` (all features) and its random-projection control encoders."""
    from .features import FEATURES
    from .features.bank import FeatureBank
    from .features.networks import random_projection
    from .features.train import control_seeds

    try:
        bank = FeatureBank(list(FEATURES), bank_dir)
    except ValueError as error:
        raise click.UsageError(str(error)) from None
    encoders = dict(zip(FEATURES, bank.encoders, strict=True))
    return encoders, [random_projection(s) for s in control_seeds(Recipe(seed=seed, controls=controls))]


_readout_options = option_group(
    click.option("--frames", "frames_dir", type=click.Path(file_okay=False, path_type=Path),
                 default=Path("bank") / "frames", show_default=True, help="Where rendered frames are cached."),
    click.option("--readout-frames", type=click.IntRange(1), default=3000, show_default=True,
                 help="Vision-split frames (learning buildings, another seed) the linear readouts train on."),
    click.option("--controls", type=click.IntRange(1), default=_RECIPE.controls, show_default=True,
                 help="Random-projection seeds (the bank's controls) the readouts are compared with."),
    click.option("--readout-steps", type=click.IntRange(1), default=300, show_default=True,
                 help="Adam steps of each linear readout (batches of 128)."),
    click.option("--seed", type=SEED, default=0, show_default=True),
)  # shared by `features transfer` and `features readouts`


@features.command("transfer")
@click.option("--bank", "bank_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("bank"),
              show_default=True, help="The trained bank.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="The TSV to write.")
@click.option("--val-frames", type=click.IntRange(1), default=2000, show_default=True,
              help="Val-building frames the readouts are scored on.")
@_readout_options
def features_transfer(bank_dir, out, val_frames, frames_dir, readout_frames, controls, readout_steps, seed):
    """Measure the bank's transfer matrix: a linear readout from every frozen encoder to every
    feature's target, scored on val-building frames and normalised by random projection."""
    import sys

    import numpy as np

    from .features import FEATURES
    from .features.train import load_or_render
    from .features.transfer import transfer_matrix, write_matrix

    encoders, control_encoders = _bank_and_controls(bank_dir, seed, controls)
    train = load_or_render("learn", readout_frames, seed + 1, frames_dir)
    val = load_or_render("val", val_frames, seed, frames_dir)
    errors, control_errors = transfer_matrix(encoders, control_encoders, train, val, seed, readout_steps)
    random_errors = control_errors.mean(0)
    write_matrix(out, list(FEATURES), errors, random_errors, "midbench " + " ".join(sys.argv[1:]))
    quality = random_errors[None, :] / errors
    diagonal = np.diag(quality)
    own_best = sum(int(np.argmax(quality[:, j]) == j) for j in range(len(FEATURES)))
    click.echo(f"wrote {out}; own-target quality (random projection = 1): median {np.median(diagonal):.3f}, "
               f"min {diagonal.min():.3f} ({FEATURES[int(np.argmin(diagonal))]}); "
               f"{own_best} of {len(FEATURES)} encoders are the best linear source for their own target")


@features.command("readouts")
@click.option("--bank", "bank_dir", type=click.Path(file_okay=False, path_type=Path),
              help="A bank directory (default: the bank shipped in the package).")
@click.option("--split", type=SPLIT_CHOICE, default="test", show_default=True,
              help="The buildings the readouts are scored on (never seen by the bank).")
@click.option("--score-frames", type=click.IntRange(1), default=2000, show_default=True)
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write the figures here.")
@_readout_options
def features_readouts(bank_dir, split, score_frames, json_path, frames_dir, readout_frames, controls, readout_steps,
                      seed):
    """Each feature's own target decoded by a linear readout from its frozen encoder on frames of
    unseen buildings, next to the same readout from each random-projection control."""
    from .features import FEATURES
    from .features.bank import shipped_bank
    from .features.labels import LABELS
    from .features.train import SCORE_NAMES, beats_controls, load_or_render
    from .features.transfer import own_target_readouts

    encoders, control_encoders = _bank_and_controls(bank_dir or shipped_bank(), seed, controls)
    train = load_or_render("learn", readout_frames, seed + 1, frames_dir)
    scored = load_or_render(split, score_frames, seed, frames_dir)
    readouts = own_target_readouts(encoders, control_encoders, train, scored, seed, readout_steps)
    click.echo(f"linear readouts on {score_frames} frames of the {split} buildings "
               f"(trained on {readout_frames} vision frames); random projection: {controls} seeds")
    click.echo("| feature | score | error | random projection (range) | ratio | beats it |")
    click.echo("|---|---|---|---|---|---|")
    for name in FEATURES:
        r = readouts[name]
        r["ratio"] = sum(r["controls"]) / len(r["controls"]) / r["error"]
        r["beats_random_projection"] = beats_controls(r["error"], r["controls"])
        click.echo(f"| {name} | {SCORE_NAMES[LABELS[name].kind]} | {r['error']:.4f} | {min(r['controls']):.4f}-"
                   f"{max(r['controls']):.4f} | {r['ratio']:.2f} | {'yes' if r['beats_random_projection'] else 'NO'} |")
    beaten = sum(r["beats_random_projection"] for r in readouts.values())
    click.echo(f"{beaten} of {len(FEATURES)} features beat every control by more than the controls' range; "
               "ratio (controls' mean error / error): "
               + ", ".join(f"{n} {readouts[n]['ratio']:.2f}" for n in ("depth_zbuffer", "depth_euclidean", "normal")))
    if json_path:
        json_path.write_text(json.dumps({"split": split, "score_frames": score_frames, "readout_frames": readout_frames,
                                         "seed": seed, "features": readouts}, indent=1) + "\n")


@features.command("cards")
@click.option("--bank", "bank_dir", type=click.Path(file_okay=False, path_type=Path),
              help="A bank directory (default: the bank shipped in the package).")
def features_cards(bank_dir):
    """The bank's cards as a Markdown table: each feature's val error next to its random-projection
    controls', after the data and the architecture they record."""
    from .features import FEATURES
    from .features.bank import shipped_bank

    directory = bank_dir or shipped_bank()
    cards = {n: json.loads((directory / f"{n}.json").read_text()) for n in FEATURES
             if (directory / f"{n}.json").is_file()}
    if cards:
        first = next(iter(cards.values()))
        for part, data in first.get("data", {}).items():
            if isinstance(data, dict):
                click.echo(f"{part}: {data['frames']:,} frames of {data['buildings']} {data['split']}-split buildings")
        if "architecture" in first:
            arch = first["architecture"]
            click.echo(f"encoder: {arch['parameters']:,} parameters, receptive field {arch['receptive_field_px']} "
                       f"pixels, {arch['input']} -> {arch['output']}")
    click.echo("| feature | score | train error | val error | random projection (val: mean, range) | kept step "
               "| beats it |")
    click.echo("|---|---|---|---|---|---|---|")
    for name in FEATURES:
        if name not in cards:
            click.echo(f"| {name} | (not trained) | | | | | |")
            continue
        card = cards[name]
        verdict = "yes" if card["beats_random_projection"] else "NO"
        train = f"{card['train_error']:.4f}" if "train_error" in card else "-"
        control = f"{card['random_projection_val_error']:.4f}"
        if "random_projection_val_range" in card:
            low, high = card["random_projection_val_range"]
            control += f" ({low:.4f}-{high:.4f}, {len(card['random_projection'])} seeds)"
        click.echo(f"| {name} | {card['score']} | {train} | {card['val_error']:.4f} | {control} | "
                   f"{card.get('kept_step', '-')} | {verdict} |")


@features.command("bench")
@click.option("--batch", type=click.IntRange(1), default=512, show_default=True)
@click.option("--repeats", type=click.IntRange(1), default=10, show_default=True)
@click.option("--precisions", default="fp32,bf16", show_default=True,
              help="Comma-separated precisions to time (bf16 where the CPU has bf16 matrix units).")
def features_bench(batch, repeats, precisions):
    """Feature extraction speed: frames per second for one feature, batched, in each precision (the
    encoder's cost does not depend on its weights, so a freshly initialised one is timed)."""
    import torch

    from .bench import encoder_frames_per_second
    from .features.networks import Encoder, parameter_count, receptive_field
    from .precision import PRECISIONS

    allowed = [p for p in PRECISIONS if p != "auto"]
    chosen = comma_list(precisions)
    bad = [p for p in chosen if p not in allowed]
    if bad or not chosen:
        raise click.BadParameter(f"{bad or precisions!r} not allowed; allowed: {', '.join(allowed)}",
                                 param_hint="--precisions")
    encoder = Encoder()
    click.echo(f"encoder: {parameter_count(encoder):,} parameters, receptive field {receptive_field(encoder)} "
               f"pixels; batches of {batch} frames of 64 x 64 on {torch.get_num_threads()} threads")
    for precision in chosen:
        rate = encoder_frames_per_second(precision, batch, repeats)
        click.echo(f"{precision}: one feature, median {rate:,.0f} frames/s over {repeats} repeats")


@main.command("bench-env-lifecycle")
@click.option("--envs", "env_ids", default=",".join(ENV_IDS), show_default=True, help="Comma-separated env ids.")
@click.option("--count", type=click.IntRange(1), default=200, show_default=True, help="Envs made and closed per id.")
@click.option("--pool/--no-pool", default=True, show_default=True,
              help="Reuse split buildings' simulators within the process (envs/sim_pool.py), or build each anew.")
def bench_env_lifecycle(env_ids, count, pool):
    """Time and memory of making, resetting and closing environments in one process (Linux)."""
    from .bench import env_lifecycle

    for row in env_lifecycle(comma_list(env_ids), count, pool):
        click.echo(f"{row['env']:14s} pool {'on ' if row['pool'] else 'off'}: {row['seconds_per_env'] * 1000:7.1f} ms "
                   f"and {row['mib_per_env']:+.3f} MiB resident per env over {count} envs")


@main.command("bench-sandbox")
@click.option("--agent", "agent_file", type=click.Path(dir_okay=False, path_type=Path),
              default="examples/random_agent.py", show_default=True)
@click.option("--task", type=TASK_CHOICE, default="MidNav", show_default=True)
@click.option("--episodes", type=click.IntRange(1), default=25, show_default=True,
              help="Frozen episodes of the first val building per timing.")
@click.option("--repeats", type=click.IntRange(1), default=3, show_default=True)
@click.option("--full", is_flag=True, help="Also a complete verified evaluation of the first seed on a fresh "
                                           "challenge split (what one worker does a job).")
def bench_sandbox(agent_file, task, episodes, repeats, full):
    """The sandbox's cost: an episode in process against in the sandbox; with --full, a whole verified evaluation."""
    from .agents import AgentError
    from .bench import sandbox_overhead, verified_evaluation
    from .sandbox import bwrap_available

    if not bwrap_available():
        raise click.ClickException("bubblewrap (bwrap) is not installed or cannot run here: apt-get install bubblewrap")
    try:
        row = sandbox_overhead(agent_file, task, episodes, repeats)
        click.echo(f"{agent_file} on {task} val, {episodes} episodes, median of {repeats}: in process "
                   f"{row['in_process_ms']:.0f} ms an episode, sandboxed {row['sandboxed_ms']:.0f} ms "
                   f"({row['ratio']:.2f} x)")
        if full:
            done = verified_evaluation(agent_file, task)
            click.echo(f"challenge split made in {done['make_seconds']:.0f} s; a complete verified {task} evaluation "
                       f"of one seed: {done['episodes']} episodes, {done['steps']:,} steps in {done['seconds']:.0f} s "
                       f"({done['steps'] / done['seconds']:,.0f} steps/s)")
    except AgentError as error:
        raise click.ClickException(str(error)) from None


@main.command("select-features")
@click.option("--k", "k", type=int, required=True, help="The largest number of features in the set (k >= 1).")
@click.option("--affinity", "affinity_spec", default="taskonomy", show_default=True,
              help="taskonomy, midbench (the bank's transfer matrix) or a square affinity FILE (TSV/CSV).")
@click.option("--multi-source", "multi_source", type=click.Path(dir_okay=False),
              help="JSON list of multi-source transfers {sources, target, affinity} (the supplement's variant).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
def select_features(k, affinity_spec, multi_source, as_json):
    """The max-coverage feature set of size at most K: its features, its covering distance, and
    which feature covers which target."""
    from .features import FEATURES, VISUALPRIORS_MAX_COVERAGE
    from .features import affinity as affinities
    from .features.selection import select

    if k < 1:
        raise click.BadParameter(f"{k} is not allowed; allowed: an integer of at least 1", param_hint="--k")
    try:
        affinity = affinities.load(affinity_spec)
        transfers = affinity.transfers()
        if multi_source:
            transfers += affinities.multi_source_transfers(multi_source, affinity)
        chosen = select(transfers, affinity.sources, affinity.targets, k)
    except ValueError as error:
        raise click.UsageError(str(error)) from None
    cover = {t: {"sources": list(e.sources), "distance": round(e.distance, 6)} for t, e in sorted(chosen.cover.items())}
    # what the paper's released package hard-codes for Taskonomy's affinities, beside our solver's set
    visualpriors = VISUALPRIORS_MAX_COVERAGE.get(k) if affinity.name == "taskonomy" else None
    if as_json:
        click.echo(json.dumps({"k": k, "affinity": affinity.name, "features": list(chosen.features),
                               "delta": chosen.delta, "cover": cover,
                               **({"visualpriors": list(visualpriors)} if visualpriors else {})}, indent=1))
        return
    click.echo(f"max-coverage set (k = {k}, affinity {affinity.name}): {', '.join(chosen.features)}")
    click.echo(f"covering distance delta = {chosen.delta:.4f}")
    click.echo(f"  {'target':18s} {'covered by':36s} distance")
    for target, edge in cover.items():
        click.echo(f"  {target:18s} {' + '.join(edge['sources']):36s} {edge['distance']:.4f}")
    outside = [f for f in FEATURES if f not in affinity.sources and f not in affinity.targets]
    sources_only = [f for f in affinity.sources if f not in affinity.targets]
    if outside or sources_only:
        click.echo(f"not in these affinities: {', '.join(outside) or '-'}; "
                   f"sources only: {', '.join(sources_only) or '-'}")
    if visualpriors:
        click.echo(f"visualpriors (the paper's package) hard-codes for k = {k}: {', '.join(visualpriors)} "
                   "(its solver code does not run in any release)")


@main.command("bench-selector")
@click.option("--repeats", type=click.IntRange(1), default=5, show_default=True)
def bench_selector(repeats):
    """Time the max-coverage selector on Taskonomy's affinities for k = 1..4 (median of repeats)."""
    from .bench import selector_seconds

    sets, seconds, table = selector_seconds(repeats)
    for k, features in sets.items():
        click.echo(f"k = {k}: {', '.join(features)}")
    click.echo(f"k = 1..4 in all: median {seconds:.3f} s over {repeats} repeats "
               f"({len(table.sources)} sources, {len(table.targets)} targets, {len(table.transfers())} transfers)")


def _add_commands():
    from .cli_baselines import COMMANDS as BASELINES
    from .cli_leaderboard import COMMANDS as LEADERBOARD
    from .cli_pictures import COMMANDS as PICTURES
    from .cli_scoring import COMMANDS as SCORING

    for command in PICTURES + SCORING + BASELINES + LEADERBOARD:
        main.add_command(command)


_add_commands()

if __name__ == "__main__":
    main()
