"""Learning curves attached to a leaderboard entry: a run directory's ``curves.csv`` (``midbench
train`` writes it: ``frames,split,mean_return,episodes`` and, since study-2.1, ``success,mean_length``;
``train`` rows are the training episodes' returns, ``test`` rows the main test building's first
episodes), checked, and drawn (the returns).

Like the results file they belong to, curves are self-reported: the board shows them as the
submitter's, they do not enter any statistic.
"""

from __future__ import annotations

import csv
import io

FIELDS = ["frames", "split", "mean_return", "episodes"]
OPTIONAL_FIELDS = ["success", "mean_length"]  # written since study-2.1; not stored
SPLITS = ("train", "test")
MAX_CURVE_BYTES = 1024 * 1024
MAX_CURVE_ROWS = 10_000
# Far beyond any run, small enough to draw: a 4,000-digit frames value was once stored, then broke its PNG.
MAX_FRAMES, MAX_EPISODES, MAX_ABS_RETURN = 10**12, 10**7, 1e9


class CurvesError(ValueError):
    """Curves that cannot be attached, with the reason."""


def _shown(row: dict, limit: int = 40) -> dict:
    """A row as an error message quotes it: each value cut to ``limit`` characters."""
    return {k: v if len(str(v)) <= limit else f"{str(v)[:limit]}..." for k, v in row.items()}


def parse_curves(text: bytes | str) -> list[dict]:
    """The rows of a curves.csv, checked: the header, finite numbers, known splits, frames that do
    not go back within a split."""
    if len(text) > MAX_CURVE_BYTES:
        raise CurvesError(f"the curves are {len(text)} bytes; at most {MAX_CURVE_BYTES} are taken")
    if isinstance(text, bytes):
        try:
            text = text.decode()
        except UnicodeDecodeError:
            raise CurvesError("the curves are not UTF-8 text (a curves.csv of a run directory is)") from None
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames not in (FIELDS, FIELDS + OPTIONAL_FIELDS):
        raise CurvesError(f"the curves' header is {reader.fieldnames}; allowed: {','.join(FIELDS)}, optionally "
                          f"followed by {','.join(OPTIONAL_FIELDS)} (a run directory's curves.csv)")
    rows, last = [], {}
    for number, row in enumerate(reader, 2):
        if number - 1 > MAX_CURVE_ROWS:
            raise CurvesError(f"the curves have more than {MAX_CURVE_ROWS} rows")
        try:
            frames, episodes, value = int(row["frames"]), int(row["episodes"]), float(row["mean_return"])
        except (TypeError, ValueError):
            raise CurvesError(f"line {number}: frames and episodes must be integers, mean_return a number") from None
        if (row["split"] not in SPLITS or not 0 <= frames <= MAX_FRAMES or not 1 <= episodes <= MAX_EPISODES
                or not abs(value) <= MAX_ABS_RETURN):
            raise CurvesError(f"line {number}: {_shown(row)}: allowed: split train or test, frames 0 to at most "
                              f"{MAX_FRAMES:g}, episodes 1 to at most {MAX_EPISODES:g}, a mean_return of at most "
                              f"{MAX_ABS_RETURN:g} either way")
        if frames < last.get(row["split"], -1):
            raise CurvesError(f"line {number}: frames {frames} go back from {last[row['split']]} in {row['split']}")
        last[row["split"]] = frames
        rows.append({"frames": frames, "split": row["split"], "mean_return": value, "episodes": episodes})
    if not rows:
        raise CurvesError("the curves have no rows")
    return rows


def curves_png(rows: list[dict], title: str) -> bytes:
    """Train (solid) and main-test-building (dashed) return against frames, as PNG bytes."""
    from midbench.plots import plain_text  # matplotlib: only when something is drawn (the server starts faster)

    return plain_text(_draw)(rows, title)


def _draw(rows: list[dict], title: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for split, style in (("train", "-"), ("test", "--")):
        points = [(r["frames"], r["mean_return"]) for r in rows if r["split"] == split]
        if points:
            ax.plot(*zip(*points, strict=True), style, marker=".", label=f"{split} return")
    ax.set_xlabel("training frames")
    ax.set_ylabel("mean episode return")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=110, format="png")
    plt.close(fig)
    return buffer.getvalue()
