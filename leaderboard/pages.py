"""The leaderboard's HTML pages and the board's RR_blind chart (Jinja2 with autoescaping: nothing a
submitter writes reaches a page unescaped). The server and the static export render the same
pages at the same relative paths: ``index.html``, ``boards/<task>-<split>.html`` (with its chart
``boards/<task>-<split>.png``), ``submissions/<id>.html``.
"""

from __future__ import annotations

import io
import re

from jinja2 import DictLoader, Environment, select_autoescape
from markupsafe import Markup, escape

from midbench.envs import splits
from midbench.envs.buildings import CHALLENGE
from midbench.envs.tasks import TASKS
from midbench.results import EVALUATED_SPLITS

from .board import COUNTERPART, REFERENCE_USER

# The board's table fits a 1,400 px window with every column (tests/test_leaderboard.py): headers,
# names, dates and notes wrap, names only where breakable() lets them.
STYLE = """body{font-family:system-ui,sans-serif;margin:2em 1.5em;line-height:1.4}p,.how{max-width:60em}
table{border-collapse:collapse;font-size:.92em}
td,th{padding:.25em .4em;border-bottom:1px solid #ddd;text-align:right;white-space:nowrap;vertical-align:top}
th{cursor:pointer;white-space:normal;vertical-align:bottom}
td.name{white-space:normal;min-width:9em;max-width:17em;overflow-wrap:break-word}
td.user{white-space:normal;max-width:12em;overflow-wrap:break-word}
td.date,td.note{white-space:normal}td.note{min-width:8em;max-width:16em}td.date span,td small{white-space:nowrap}
td.name small{display:block}
td.l,th.l{text-align:left}th[data-order=asc]::after{content:" \\25B2"}
th[data-order=desc]::after{content:" \\25BC"}tr.sig td{background:#e8f5e9}
.note{color:#8a6d3b}.how{background:#f6f8fa;padding:.6em 1em;border-radius:4px}
.unstable{background:#fff3cd;padding:.6em 1em;border-radius:4px}"""

BREAK_AFTER = re.compile(r"(?<=[:_@/.-])")  # where a long agent or user name may wrap: after its separators

SORT_SCRIPT = """<script>
document.querySelectorAll("table.sortable th").forEach((th, column) => th.addEventListener("click", () => {
  const body = th.closest("table").tBodies[0], rows = Array.from(body.rows);
  const ascending = th.dataset.order !== "asc";
  th.closest("tr").querySelectorAll("th").forEach(other => delete other.dataset.order);
  th.dataset.order = ascending ? "asc" : "desc";
  const key = row => { const cell = row.cells[column], value = cell.dataset.value ?? cell.textContent.trim();
                       const number = parseFloat(value); return isNaN(number) ? value.toLowerCase() : number; };
  rows.sort((a, b) => { const x = key(a), y = key(b); return (x > y ? 1 : x < y ? -1 : 0) * (ascending ? 1 : -1); });
  rows.forEach(row => body.appendChild(row));
}));
</script>"""

BASE = """<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{{ title }}</title>
<style>{{ style }}</style></head><body><p><a href="{{ root }}index.html">MidBench leaderboard</a></p>
<h1>{{ title }}</h1>{% block body %}{% endblock %}</body></html>"""

INDEX = """{% extends "base" %}{% block body %}
<p>Agents ranked by reward relative to blind (RR_blind) on each task of MidBench {{ version }};
significance: one-sided seed-aware tests against scratch, Benjamini-Hochberg at Q = 20 % across a
board's entries. Submit with <code>midbench submit RESULTS --server URL --token TOKEN</code>.</p>
<table><thead><tr><th class="l">task</th>{% for split in splits %}<th class="l">{{ split }}</th>{% endfor %}
</tr></thead><tbody>{% for task in tasks %}<tr><td class="l">{{ task }}</td>{% for split in splits %}
{% set b = boards.get((task, split)) %}<td class="l">{% if b %}<a href="boards/{{ task }}-{{ split }}.html">
{{ plural(b.entries | length, "entry", "entries") }}</a>{% else %}no entries yet{% endif %}</td>{% endfor %}
</tr>{% endfor %}</tbody></table>{% endblock %}"""

BOARD = """{% extends "base" %}{% block body %}
<p>MidBench {{ version }}: every entry is a complete evaluation (every frozen {{ board.split }} episode,
for each seed: one seed is one trained policy). {{ plural(board.entries | length, "entry", "entries") }}.</p>
{% if board.rr_unstable %}<p class="unstable" id="unstable"><b>RR_blind is unstable on this board</b>: the
reference blind's mean return is close to the task's floor r_min ({{ r_min }}), so the ratio magnifies small
differences (and below r_min turns over, giving the worst entries the largest values). The chart shows each
entry's mean return instead; read mean return, success and SPL, not RR_blind.</p>{% endif %}
{% if has_chart %}<p><img id="chart" src="{{ board.task }}-{{ board.split }}.png"
alt="{{ 'mean return' if board.rr_unstable else 'RR_blind' }} of each entry"></p>{% endif %}
<table id="board" class="sortable"><thead><tr><th>rank</th><th class="l">agent</th><th class="l">submitter</th>
<th>RR_blind</th><th>95% interval</th>{% if explore %}<th>coverage m²</th>{% else %}<th>success</th><th>SPL</th>
{% endif %}<th>mean return</th><th>p vs scratch</th><th>q</th><th>significant</th><th>seeds</th><th>episodes</th>
{% if gaps %}<th>{{ other }} return</th><th>gap test - challenge</th>{% endif %}
<th class="l">submitted (UTC)</th><th class="l">note</th></tr></thead><tbody>
{% macro cell(v) %}<td data-value="{{ num(v) }}">{{ fmt(v) }}</td>{% endmacro %}
{% for e in board.entries %}<tr class="{{ 'sig' if e.significant else '' }}"><td>{{ e.rank }}</td>
<td class="l name"><a href="../submissions/{{ e.id }}.html">{{ breakable(e.agent) }}</a>{% if e.encoder %}
<small class="encoder">{{ "{:,}".format(e.encoder.parameters) }} parameters</small>{% endif %}{% if e.curves %}
<small><a href="../submissions/{{ e.id }}.html#curves">learning curves</a></small>{% endif %}</td>
<td class="l user">{{ breakable(e.user) }} <small>({{ "reference" if e.reference else ("verified" if e.verified
else "self-reported") }})</small></td>
{{ cell(e.rr_blind) }}<td data-value="{{ num(e.rr_low) }}">{% if e.rr_low is not none %}[{{ fmt(e.rr_low) }},
{{ fmt(e.rr_high) }}]{% else %}-{% endif %}</td>
{% if explore %}{{ cell(e.coverage_m2) }}{% else %}{{ cell(e.success) }}{{ cell(e.spl) }}{% endif %}
{{ cell(e.mean_return) }}{{ cell(e.p_value) }}{{ cell(e.q_value) }}
<td>{{ "yes" if e.significant else ("control" if e.key == board.control else "") }}</td>
<td>{{ e.seeds | length }}</td><td>{{ e.episodes }}</td>
{% if gaps %}{{ cell(e.counterpart_return) }}{{ cell(e.gap) }}{% endif %}
<td class="l date">{% for part in e.created.split(" ") %}<span>{{ part }}</span> {% endfor %}</td>
<td class="l note">{{ e.note }}</td></tr>{% endfor %}
</tbody></table>{% for n in board.notes %}<p class="note">{{ n }}</p>{% endfor %}
<div class="how"><h2>How to read this</h2>
<p><b>RR_blind</b> is an entry's mean return relative to the blind agent's, each measured from the task's
floor r_min ({{ r_min }}): (R - r_min) / (R_blind - r_min). 1 is blind's level; above 1 the entry uses
what it sees. The interval is a 95 % bootstrap over seeds. "unstable" marks a board where blind is
close to r_min, so the ratio magnifies small differences.</p>
<p><b>p vs scratch</b> is a one-sided test that the entry's seeds score above scratch's: an exact
rank test on the seed means (the seed is the unit, because episodes of one policy are not
independent). <b>q</b> is the Benjamini-Hochberg adjusted p across the board; "significant" means q &le; {{ board.q }}:
among the entries marked, at most {{ (board.q * 100) | round | int }} % are expected to be false discoveries.
Click a column's header to sort by it.</p>
{% if board.split == "challenge" %}<p>Entries here are <b>verified</b>: the server ran each agent itself,
sandboxed, on challenge buildings made from a secret with the test split's recipe, which no one outside
it has seen (<code>midbench submit --agent</code>).</p>{% else %}<p>Entries are <b>self-reported</b>: a
results file's checksum catches edits after it was written, not a forger; the benchmark's own entries
(from <code>baselines/reference</code>) are marked <b>reference</b>, and only they set the calibration
(blind) and the control (scratch).</p>{% endif %}{% if gaps %}<p>The <b>gap</b> is an agent's mean return on
the test buildings (self-reported, shipped with the package, so one can tune to them) minus its verified
mean return on the challenge buildings, for the same submitter and agent name: a large positive gap
is what overfitting to the test buildings looks like.</p>{% endif %}</div>
<p>JSON: <code>/api/boards/{{ board.task }}/{{ board.split }}</code></p>""" + SORT_SCRIPT + """
{% endblock %}"""

JOB = """{% extends "base" %}{% block body %}
<table><tbody>{% for k, v in fields %}<tr><th class="l">{{ k }}</th><td class="l">{{ v }}</td></tr>{% endfor %}
</tbody></table>{% if job.state == "done" %}<p>Its verified entry:
<a href="../submissions/{{ job.submission_id }}.html">submission {{ job.submission_id }}</a> on the
<a href="../boards/{{ job.task }}-challenge.html">{{ job.task }} challenge board</a>.</p>
{% elif job.state == "failed" %}<h2>Why it failed</h2><pre>{{ job.error }}</pre>
{% else %}<p>The server evaluates queued agents one at a time, sandboxed, on every episode of the task's
challenge split; reload this page to follow it.</p>{% endif %}
<p>JSON: <code>/api/jobs/{{ job.id }}</code></p>{% endblock %}"""

SUBMISSION = """{% extends "base" %}{% block body %}
<table><tbody>{% for k, v in fields %}<tr><th class="l">{{ k }}</th><td class="l">{{ v }}</td></tr>{% endfor %}
</tbody></table><p>{% if reference %}A reference entry of the benchmark (baselines/reference).{% elif verified %}
Verified: the server ran this agent itself, sandboxed, on its challenge buildings.{% else %}
Self-reported: the file's checksum catches edits, not forgers.{% endif %}</p>
{% if encoder %}<h2 id="encoder">Encoder (described by the submitter)</h2>
<table><tbody><tr><th class="l">name</th><td class="l">{{ encoder.name }}</td></tr>
<tr><th class="l">parameters</th><td class="l">{{ "{:,}".format(encoder.parameters) }}</td></tr>
<tr><th class="l">frames</th><td class="l">{{ encoder.resolution }} x {{ encoder.resolution }}</td></tr>
<tr><th class="l">output per frame</th><td class="l">{{ encoder.output | join(" x ") }}</td></tr>
<tr><th class="l">encoder file SHA-256</th><td class="l"><code>{{ encoder.sha256 }}</code></td></tr>
</tbody></table>{% endif %}
{% if curves %}<h2 id="curves">Learning curves (attached by the submitter)</h2>
<p><img id="curves-chart" src="{{ id }}-curves.png" alt="train and test return against frames"></p>{% endif %}
<h2>Mean return per seed</h2><table><thead><tr><th>seed</th><th>mean return</th></tr></thead>
<tbody>{% for seed, value in per_seed %}<tr><td>{{ seed }}</td><td>{{ fmt(value) }}</td></tr>{% endfor %}
</tbody></table>{% endblock %}"""

_environment = Environment(loader=DictLoader({"base": BASE, "index": INDEX, "board": BOARD, "submission": SUBMISSION,
                                              "job": JOB}),
                           autoescape=select_autoescape(default=True, default_for_string=True))
_environment.globals.update(
    fmt=lambda v: "-" if v is None else ("yes" if v is True else "no" if v is False else
                                         f"{v:.3g}" if isinstance(v, float) and 0 < abs(v) < 1e-3 else
                                         f"{v:.3f}" if isinstance(v, float) else str(v)),
    num=lambda v: "-1e308" if v is None else repr(float(v)),  # sort keys: a missing value sorts lowest
    plural=lambda n, one, many: f"{n} {one if n == 1 else many}",
    breakable=lambda name: Markup("<wbr>").join(escape(part) for part in BREAK_AFTER.split(name)))
_templates = {name: _environment.get_template(name) for name in ("index", "board", "submission", "job")}


def index_page(boards: list[dict]) -> str:
    by_name = {(b["task"], b["split"]): b for b in boards}
    shown = EVALUATED_SPLITS + ((CHALLENGE,) if any(split == CHALLENGE for _, split in by_name) else ())
    return _templates["index"].render(title="MidBench leaderboard", style=STYLE, root="", boards=by_name,
                                      tasks=splits.TASKS, splits=shown, version=splits.benchmark_version())


def has_chart(board: dict) -> bool:
    return any(e.get("rr_blind") is not None for e in board["entries"])


def board_page(board: dict, version: str) -> str:
    spec = TASKS[board["task"]]
    gaps = any(e.get("gap") is not None for e in board["entries"])
    other = COUNTERPART.get(board["split"], "")
    return _templates["board"].render(title=f"{board['task']} ({board['split']})", style=STYLE, root="../",
                                      board=board, version=version, explore=not spec.goal_reaching,
                                      has_chart=has_chart(board), r_min=spec.r_min, gaps=gaps, other=other)


def board_chart(board: dict) -> bytes:
    """The harness's RR_blind bar chart (``midbench plot bars``) of a board, as PNG bytes."""
    from midbench.compare import Row, TaskComparison
    from midbench.plots import rr_bars

    rows = [Row(agent=e["key"], seeds=len(e["seeds"]), episodes=e["episodes"], mean_return=e["mean_return"],
                rr_blind=e["rr_blind"], rr_low=e["rr_low"], rr_high=e["rr_high"], success=e["success"],
                spl=e["spl"], coverage_m2=e["coverage_m2"], p_value=e["p_value"], q_value=e["q_value"],
                significant=e["significant"], note=e["note"]) for e in board["entries"] if e["rr_blind"] is not None]
    comparison = TaskComparison(board["task"], board["split"], board["control"] or "scratch",
                                board["calibration"], "seeds", board["q"], rows)
    buffer = io.BytesIO()
    rr_bars(comparison, buffer)
    return buffer.getvalue()


def submission_page(submission: dict) -> str:
    fields = [(k, submission[k]) for k in ("id", "agent", "user", "task", "split", "episodes", "benchmark_version",
                                            "checksum", "created")]
    fields.insert(5, ("seeds", ", ".join(map(str, submission["seeds"]))))
    if submission.get("set_apart"):  # an older store's entry whose seeds are one sample: on its board, untested
        fields.append(("set apart", submission["set_apart"]))
    per_seed = sorted((int(s), v) for s, v in submission["mean_return_per_seed"].items())
    return _templates["submission"].render(title=f"Submission {submission['id']}: {submission['agent']}",
                                           style=STYLE, root="../", fields=fields, per_seed=per_seed,
                                           reference=submission["user"] == REFERENCE_USER,
                                           curves=submission.get("has_curves", False), id=submission["id"],
                                           encoder=submission.get("encoder"),
                                           verified=submission["split"] == CHALLENGE)


def job_page(job: dict) -> str:
    """A verified-evaluation job's page: its state, and its entry or the reason it failed."""
    fields = [(k, job[k] if job[k] is not None else "-") for k in ("id", "task", "entry", "state", "attempts",
                                                                     "created", "started", "finished")]
    return _templates["job"].render(title=f"Job {job['id']}: {job['entry']} on {job['task']}", style=STYLE,
                                    root="../", fields=fields, job=job)
