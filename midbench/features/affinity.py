"""Affinities between features (how well one feature's encoder serves another's target), and the
distances the max-coverage selector covers with.

Sources of affinities:

- ``taskonomy``: Taskonomy's first-order task affinities (AHP-normalised, higher is better),
  shipped as ``midbench/data/taskonomy_affinity_first_order.tsv`` from the public Taskonomy
  repository. Its rows and columns use Taskonomy's task names; :data:`TASKONOMY_NAMES` maps them
  to the bank's. ``class_scene`` is in neither, and ``inpainting`` and ``jigsaw`` are sources
  only: the selector can use them to cover others but need not cover them.
- ``midbench``: the bank's own transfer matrix, measured Taskonomy-style (``midbench/data/
  midbench_transfer.tsv``) once the bank is trained.
- a file: a square TSV or CSV over bank features, a header row of targets and a first column of
  sources in the same order, affinities as numbers (higher is better, the diagonal is each
  feature's own encoder).

Distance of a transfer to target t: ``d = 1 - a / a_best(t)``, clipped to [0, 1], where
``a_best(t)`` is the best affinity any single encoder (t's own included) reaches on t. A feature
covers itself at distance 0.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from . import FEATURES

TASKONOMY_NAMES = {
    "autoencoder": "autoencoding", "class_1000": "class_object", "curvature": "curvature", "denoise": "denoising",
    "edge2d": "edge_texture", "edge3d": "edge_occlusion", "impainting_whole": "inpainting", "jigsaw": "jigsaw",
    "keypoint2d": "keypoints2d", "keypoint3d": "keypoints3d", "reshade": "reshading", "rgb2depth": "depth_zbuffer",
    "rgb2mist": "depth_euclidean", "rgb2sfnorm": "normal", "room_layout": "room_layout",
    "segment25d": "segment_unsup25d", "segment2d": "segment_unsup2d", "segmentsemantic_rb": "segment_semantic",
    "vanishing_point_well_defined": "vanishing_point",
}


@dataclass(frozen=True)
class Transfer:
    """An edge of the transfer graph: encoders of ``sources`` together serving ``target``."""

    sources: tuple[str, ...]
    target: str
    distance: float


@dataclass
class Affinity:
    name: str
    sources: list[str]  # features that can be selected
    targets: list[str]  # features that must be covered
    values: np.ndarray  # (len(sources), len(targets)), higher is better
    best: np.ndarray  # (len(targets),) best single-encoder affinity per target

    def distance(self, value: float, target: str) -> float:
        best = self.best[self.targets.index(target)]
        return float(min(1.0, max(0.0, 1.0 - value / best))) if best > 0 else 1.0

    def transfers(self) -> list[Transfer]:
        """First-order transfers between distinct features, plus each selectable target covering itself."""
        edges = [Transfer((t,), t, 0.0) for t in self.targets if t in self.sources]
        for i, s in enumerate(self.sources):
            for j, t in enumerate(self.targets):
                if s != t:
                    edges.append(Transfer((s,), t, self.distance(self.values[i, j], t)))
        return edges


def _data_file(name: str) -> Path:
    return Path(str(resources.files("midbench"))) / "data" / name


def _read_table(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    """(row names, column names, values) of a TSV or CSV table with '#' comment lines."""
    text = [line for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]
    dialect = "excel-tab" if "\t" in text[0] else "excel"
    rows = list(csv.reader(text, dialect=dialect))
    columns = [c.strip() for c in rows[0][1:]]
    names, values = [], []
    for k, row in enumerate(rows[1:], start=2):
        if len(row) != len(columns) + 1:
            raise ValueError(f"{path}: row {k} has {len(row) - 1} values, the header names {len(columns)} columns")
        names.append(row[0].strip())
        try:
            values.append([float(v) for v in row[1:]])
        except ValueError as error:
            raise ValueError(f"{path}: row {k} ({row[0]!r}) holds a value that is not a number: {error}") from None
    return names, columns, np.array(values, float)


def taskonomy() -> Affinity:
    """Taskonomy's first-order affinities restricted to the bank's features."""
    rows, columns, values = _read_table(_data_file("taskonomy_affinity_first_order.tsv"))
    source_rows = [i for i, r in enumerate(rows) if r in TASKONOMY_NAMES]
    target_cols = [j for j, c in enumerate(columns) if c in TASKONOMY_NAMES]
    sub = values[np.ix_(source_rows, target_cols)]
    self_row = values[rows.index("self"), target_cols]
    return Affinity("taskonomy", [TASKONOMY_NAMES[rows[i]] for i in source_rows],
                    [TASKONOMY_NAMES[columns[j]] for j in target_cols], sub, np.maximum(sub.max(0), self_row))


def from_file(path: str | Path) -> Affinity:
    """A square affinity matrix over bank features (see the module docstring for the format)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"affinity file {str(path)!r} does not exist")
    rows, columns, values = _read_table(path)
    if rows != columns:
        raise ValueError(f"{path}: the matrix must be square with the same features in rows and columns "
                         f"({len(rows)} rows, {len(columns)} columns)")
    unknown = [n for n in rows if n not in FEATURES]
    if unknown:
        raise ValueError(f"{path}: unknown features {unknown}; allowed: {', '.join(FEATURES)}")
    if len(set(rows)) != len(rows):
        raise ValueError(f"{path}: a feature is listed twice")
    if not np.isfinite(values).all():
        raise ValueError(f"{path}: the matrix holds NaN or infinite values")
    return Affinity(path.name, rows, columns, values, values.max(0))


def midbench_available() -> bool:
    return _data_file("midbench_transfer.tsv").is_file()


def midbench() -> Affinity:
    path = _data_file("midbench_transfer.tsv")
    if not path.is_file():
        raise ValueError("the midbench bank's transfer matrix has not been measured yet; "
                         "use --affinity taskonomy or an affinity FILE")
    return from_file(path)


def load(spec: str) -> Affinity:
    """``taskonomy``, ``midbench`` or a file path."""
    if spec == "taskonomy":
        return taskonomy()
    if spec == "midbench":
        return midbench()
    return from_file(spec)


def multi_source_transfers(path: str | Path, affinity: Affinity) -> list[Transfer]:
    """Higher-order transfers from a JSON list of ``{"sources": [...], "target": ..., "affinity": a}``,
    on the same scale as ``affinity`` (the supplement's variant with feature interactions)."""
    path = Path(path)
    try:
        items = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"multi-source transfers file {str(path)!r} is not readable JSON: {error}") from None
    transfers = []
    for k, item in enumerate(items if isinstance(items, list) else [None]):
        if not isinstance(item, dict) or set(item) != {"sources", "target", "affinity"}:
            raise ValueError(f"{path}: item {k} must be an object with sources, target and affinity")
        sources, target, value = item["sources"], item["target"], item["affinity"]
        if not isinstance(sources, list) or not sources or any(s not in affinity.sources for s in sources):
            raise ValueError(f"{path}: item {k} sources {sources!r} must be a list of {', '.join(affinity.sources)}")
        if target not in affinity.targets:
            raise ValueError(f"{path}: item {k} target {target!r} is not one of {', '.join(affinity.targets)}")
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{path}: item {k} affinity {value!r} is not a finite number")
        transfers.append(Transfer(tuple(sorted(set(sources))), target, affinity.distance(value, target)))
    return transfers
