"""One training recipe for every feature of the bank (``midbench features train``).

The paper's encoders learnt from millions of frames of some 600 buildings, none of them the
buildings its policies trained in. The bank does the same at its scale: it learns only from the
vision split (:data:`BANK_DATA`), a pool of buildings with textures and generator seeds of their
own that no agent ever enters.

For each feature: the encoder and a readout head train together on frames of the vision split's
learning buildings (AdamW with a cosine learning rate, the same steps, batch and weight decay for
all), with random colour changes on the frames (:func:`augment_colours`). Every ``eval_every``
steps the pair is scored on *selection* frames of the vision split's held-out buildings, and the
best-scoring state is kept. Heads of the same shape then train the same way on ``controls``
frozen random-projection encoders (one per control seed, shared by all features), and all are
scored on val-building frames (:func:`~.networks.error_fn`), which neither training nor selection
saw. Test buildings are never rendered here (``midbench features readouts`` scores on them).

The card (``<feature>.json``) records the data, the architecture, loss, score, the train,
selection and val errors of the feature and of each control, and the seeds; the encoder weights
go to ``<feature>.pt``. Training resumes from ``<feature>.ckpt`` and skips finished features.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from midbench.envs import splits

from .. import precision as numerics
from .frames import Frames, render_frames
from .labels import LABELS, inputs_and_targets
from .networks import (
    Encoder,
    class_weights,
    error_fn,
    loss_fn,
    parameter_count,
    random_projection,
    readout,
    receptive_field,
)
from .recipe import Recipe

LOSS_NAMES = {"dense": "L1", "vector": "L1", "multilabel": "binary cross-entropy, class-balanced",
              "classes": "cross-entropy, class-balanced", "dense_classes": "cross-entropy, class-balanced"}
SCORE_NAMES = {"dense": "L1", "vector": "L1", "multilabel": "balanced error over labels",
               "classes": "balanced error rate", "dense_classes": "balanced error rate per pixel"}
SELECTION_BUILDINGS_PER_FAMILY = 8  # the vision split's last 8 buildings of each family choose the step kept
CHANNEL_ORDERS = [list(p) for p in itertools.permutations(range(3))]  # the identity first
CONTROL_SEED_BASE = 500  # control c of recipe seed s: random projection seed 1000 s + 500 + c


def vision_buildings(part: str) -> list[str]:
    """The vision split's buildings the bank learns from (``learn``) or selects with (``select``)."""
    families: dict[str, list[str]] = {}
    for name in splits.vision_buildings():
        families.setdefault(name.split("_")[0], []).append(name)
    cut = -SELECTION_BUILDINGS_PER_FAMILY
    chosen = [names[:cut] if part == "learn" else names[cut:] for names in families.values()]
    return sorted(sum(chosen, []))


# Where each part of the bank's frames comes from: (split, its buildings or None for all of them).
BANK_DATA = {
    "learn": ("vision", lambda: vision_buildings("learn")),
    "select": ("vision", lambda: vision_buildings("select")),
    "val": ("val", lambda: None),
    "test": ("test", lambda: None),  # only `midbench features readouts` renders these
}


@dataclass
class BankFrames:
    learn: Frames  # vision split, learning buildings: what the encoders learn from
    select: Frames  # vision split, held-out buildings: which training step is kept
    val: Frames  # val buildings: the score on the card


def load_or_render(part: str, count: int, seed: int, cache: Path) -> Frames:
    """``count`` frames of one part of :data:`BANK_DATA`, rendered once and cached in ``cache``."""
    split, buildings = BANK_DATA[part]
    path = cache / f"frames_{part}_{count}_{seed}.npz"
    if path.is_file():
        return Frames.load(path)
    frames = render_frames(split, count, seed, buildings=buildings())
    cache.mkdir(parents=True, exist_ok=True)
    frames.save(path)
    return frames


def load_bank_frames(recipe: Recipe, cache: Path) -> BankFrames:
    return BankFrames(load_or_render("learn", recipe.learn_frames, recipe.seed, cache),
                      load_or_render("select", recipe.select_frames, recipe.seed, cache),
                      load_or_render("val", recipe.val_frames, recipe.seed, cache))


def augment_colours(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Random brightness, per-channel gain and channel order per frame: val and test buildings use
    textures the vision split never shows, so the encoders must not lean on its colours."""
    n = len(rgb)
    gain = rng.uniform(0.6, 1.4, (n, 1, 1, 1)) * rng.uniform(0.8, 1.2, (n, 1, 1, 3))
    out = np.clip(rgb * gain.astype(np.float32), 0, 255).astype(np.uint8)
    orders = rng.permuted(np.tile(np.arange(3), (n, 1)), axis=1)
    for order in CHANNEL_ORDERS[1:]:  # frame by frame indexing is 5x slower than one pass per order
        chosen = (orders == order).all(1)
        out[chosen] = out[chosen][..., order]
    return out


class LabelledFrames:
    """Frames with one feature's targets. Targets that do not depend on the frame's colours are
    computed once for all frames; the others per batch, after augmentation."""

    def __init__(self, name: str, frames: Frames):
        self.name, self.frames = name, frames
        label = LABELS[name]
        self.fixed = label.target(frames) if label.corrupt is None and not label.from_rgb else None

    def __len__(self) -> int:
        return len(self.frames)

    def batch(self, index: np.ndarray, rng: np.random.Generator, augment: bool = False):
        batch = self.frames.subset(index)
        if augment:
            batch.rgb = augment_colours(batch.rgb, rng)
        if self.fixed is not None:
            inputs, targets = batch.rgb, self.fixed[index]
        else:
            inputs, targets = inputs_and_targets(self.name, batch, rng)
        return (torch.from_numpy(np.ascontiguousarray(inputs.transpose(0, 3, 1, 2))),
                torch.from_numpy(np.ascontiguousarray(targets)))


def _forward(encoder, head, x: torch.Tensor, precision: str) -> torch.Tensor:
    with numerics.autocast(precision, "cpu"):
        return head(encoder(numerics.layout(x, precision))).float()


def score(encoder: Encoder, head: torch.nn.Module, frames: LabelledFrames, seed: int,
          precision: str = "fp32") -> float:
    """The error of ``encoder`` + ``head`` on all of ``frames`` (:func:`error_fn`, lower is better)."""
    rng = np.random.default_rng([seed, 99])
    outputs, targets = [], []
    with torch.no_grad():
        for start in range(0, len(frames), 256):
            x, y = frames.batch(np.arange(start, min(start + 256, len(frames))), rng)
            outputs.append(_forward(encoder, head, x, precision))
            targets.append(y)
    return float(error_fn(LABELS[frames.name].kind)(torch.cat(outputs), torch.cat(targets)))


def _training_weights(frames: LabelledFrames) -> torch.Tensor | None:
    label = LABELS[frames.name]
    if frames.fixed is None:
        return None  # jigsaw's orders are drawn uniformly; the other per-batch targets are regressions
    return class_weights(label.kind, torch.from_numpy(frames.fixed), label.channels)


def cosine_rate(recipe: Recipe, step: int) -> float:
    return recipe.learning_rate * 0.5 * (1 + math.cos(math.pi * step / recipe.steps))


def _fit(encoder, head, train: LabelledFrames, select: LabelledFrames, recipe, precision, rng, checkpoint,
         desc) -> dict:
    """Train ``encoder`` and ``head`` (only their trainable parameters), leave them in the state that
    scored best on ``select``; return that step and its selection error."""
    trainable = [p for p in list(encoder.parameters()) + list(head.parameters()) if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=recipe.learning_rate, weight_decay=recipe.weight_decay)
    loss = loss_fn(LABELS[train.name].kind, _training_weights(train))
    start, best = 0, {"step": 0, "selection_error": float("inf"), "encoder": None, "head": None}
    if checkpoint is not None and checkpoint.is_file():
        state = torch.load(checkpoint, weights_only=False)
        encoder.load_state_dict(state["encoder"])
        head.load_state_dict(state["head"])
        optimizer.load_state_dict(state["optimizer"])
        rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        start, best = state["step"], state["best"]
    steps = tqdm(range(start, recipe.steps), desc=desc, initial=start, total=recipe.steps, unit="step", leave=False)
    for step in steps:
        for group in optimizer.param_groups:
            group["lr"] = cosine_rate(recipe, step)
        x, y = train.batch(rng.integers(len(train), size=recipe.batch), rng, augment=True)
        value = loss(_forward(encoder, head, x, precision), y)
        optimizer.zero_grad()
        with numerics.matrix_kernels(precision, "cpu"):  # the backward's products as the forward's
            value.backward()
        optimizer.step()
        if (step + 1) % recipe.eval_every == 0 or step + 1 == recipe.steps:
            error = score(encoder, head, select, recipe.seed, precision)
            if error < best["selection_error"]:
                best = {"step": step + 1, "selection_error": error,
                        "encoder": copy.deepcopy(encoder.state_dict()), "head": copy.deepcopy(head.state_dict())}
            steps.set_postfix(selection_error=f"{error:.4f}", best=f"{best['selection_error']:.4f}")
        if checkpoint is not None and ((step + 1) % recipe.checkpoint_every == 0 or step + 1 == recipe.steps):
            torch.save({"encoder": encoder.state_dict(), "head": head.state_dict(), "optimizer": optimizer.state_dict(),
                        "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "step": step + 1,
                        "best": best}, checkpoint)
    if best["encoder"] is not None:
        encoder.load_state_dict(best["encoder"])
        head.load_state_dict(best["head"])
    return {"step": best["step"], "selection_error": best["selection_error"]}


def _train_and_score(encoder, head, data: BankFrames, name, recipe, precision, rng, checkpoint, desc) -> dict:
    labelled = {part: LabelledFrames(name, getattr(data, part)) for part in ("learn", "select", "val")}
    encoder, head = numerics.prepare(encoder, precision), numerics.prepare(head, precision)
    kept = _fit(encoder, head, labelled["learn"], labelled["select"], recipe, precision, rng, checkpoint, desc)
    train_sample = LabelledFrames(name, data.learn.subset(np.arange(min(len(data.learn), recipe.val_frames))))
    return {"kept_step": kept["step"], "selection_error": kept["selection_error"],
            "train_error": score(encoder, head, train_sample, recipe.seed, precision),
            "val_error": score(encoder, head, labelled["val"], recipe.seed, precision)}


def control_seeds(recipe: Recipe) -> list[int]:
    """The random-projection seeds of the controls (the same encoders for every feature)."""
    return [recipe.seed * 1000 + CONTROL_SEED_BASE + c for c in range(recipe.controls)]


def beats_controls(error: float, control_errors: list[float]) -> bool:
    """Below the best control by more than the controls' whole range: outside their seed spread."""
    return error < min(control_errors) - (max(control_errors) - min(control_errors))


def _data_card(data: BankFrames, seed: int) -> dict:
    card = {}
    for part in ("learn", "select", "val"):
        frames = getattr(data, part)
        names = sorted(map(str, set(frames.building)))
        card[part] = {"split": BANK_DATA[part][0], "frames": len(frames), "seed": seed,
                      "buildings": len(names), "building_names": names}
    return card


def architecture_card() -> dict:
    encoder = Encoder()
    return {"name": "Encoder", "parameters": parameter_count(encoder), "receptive_field_px": receptive_field(encoder),
            "input": "RGB 64 x 64", "output": "8 x 16 x 16"}


def train_feature(name: str, data: BankFrames, recipe: Recipe, out: Path) -> dict:
    """Train one feature's encoder, score it and its random-projection controls; write weights and card."""
    card_path = out / f"{name}.json"
    if card_path.is_file():
        return json.loads(card_path.read_text())
    out.mkdir(parents=True, exist_ok=True)
    precision = numerics.resolve_precision(recipe.precision, "cpu")
    index = sorted(LABELS).index(name)
    label = LABELS[name]
    torch.manual_seed(recipe.seed * 1000 + index)
    encoder, head = Encoder(), readout(label.kind, label.channels)
    feature = _train_and_score(encoder, head, data, name, recipe, precision,
                               np.random.default_rng([recipe.seed, index]), out / f"{name}.ckpt", name)

    controls = []
    for c, seed in enumerate(control_seeds(recipe)):
        torch.manual_seed(seed * 100 + index)
        scores = _train_and_score(random_projection(seed), readout(label.kind, label.channels), data, name, recipe,
                                  precision, np.random.default_rng([recipe.seed, index, 1, c]), None,
                                  f"{name} (random projection {c + 1}/{recipe.controls})")
        controls.append({"seed": seed, **scores})
    control_errors = [c["val_error"] for c in controls]

    torch.save(encoder.float().to(memory_format=torch.contiguous_format).state_dict(), out / f"{name}.pt")
    card = {
        "feature": name, "target": label.kind, "channels": label.channels,
        "loss": LOSS_NAMES[label.kind], "score": SCORE_NAMES[label.kind],
        "data": _data_card(data, recipe.seed),
        "architecture": architecture_card(),
        "recipe": {**asdict(recipe), "precision": precision},
        **feature,
        "random_projection": controls,
        "random_projection_val_error": float(np.mean(control_errors)),
        "random_projection_val_range": [min(control_errors), max(control_errors)],
        "beats_random_projection": beats_controls(feature["val_error"], control_errors),
    }
    card_path.write_text(json.dumps(card, indent=1) + "\n")
    (out / f"{name}.ckpt").unlink(missing_ok=True)
    return card


def train_bank(features: list[str], recipe: Recipe, out: Path) -> list[dict]:
    data = load_bank_frames(recipe, out / "frames")
    return [train_feature(name, data, recipe, out) for name in tqdm(features, desc="features", unit="feature")]
