"""The leaderboard's HTML pages (Jinja2 with autoescaping: nothing a submitter writes reaches a
page unescaped). The server and the static export render the same pages at the same relative
paths: ``index.html``, ``boards/<task>-<split>.html``, ``submissions/<id>.html``.
"""

from __future__ import annotations

from jinja2 import DictLoader, Environment, select_autoescape

STYLE = """body{font-family:system-ui,sans-serif;margin:2em;max-width:72em}table{border-collapse:collapse}
td,th{padding:.3em .7em;border-bottom:1px solid #ddd;text-align:right}td.l,th.l{text-align:left}
tr.sig td{background:#e8f5e9}.note{color:#8a6d3b}"""

BASE = """<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{{ title }}</title>
<style>{{ style }}</style></head><body><p><a href="{{ root }}index.html">MidBench leaderboard</a></p>
<h1>{{ title }}</h1>{% block body %}{% endblock %}</body></html>"""

INDEX = """{% extends "base" %}{% block body %}
<p>Agents ranked by reward relative to blind (RR_blind) on each task; significance: one-sided
seed-aware tests against scratch, Benjamini-Hochberg at Q = 20 % across the board's entries.</p>
<ul>{% for b in boards %}<li><a href="boards/{{ b.task }}-{{ b.split }}.html">{{ b.task }} ({{ b.split }})</a>:
{{ b.entries | length }} entries</li>{% else %}<li>No submissions yet.</li>{% endfor %}</ul>
{% endblock %}"""

BOARD = """{% extends "base" %}{% block body %}
<table id="board"><thead><tr><th>rank</th><th class="l">agent</th><th class="l">submitter</th><th>RR_blind [95% CI]</th>
<th>{{ "coverage m²" if board.task == "MidExplore" else "success" }}</th>
{% if board.task != "MidExplore" %}<th>SPL</th>{% endif %}<th>mean return</th><th>q vs scratch</th><th>significant</th>
<th>seeds</th><th class="l">date</th></tr></thead><tbody>
{% for e in board.entries %}<tr class="{{ 'sig' if e.significant else '' }}"><td>{{ e.rank }}</td>
<td class="l"><a href="../submissions/{{ e.id }}.html">{{ e.agent }}</a></td><td class="l">{{ e.user }}</td>
<td>{% if e.rr_blind is not none %}{{ "%.3f" % e.rr_blind }}
[{{ "%.3f" % e.rr_low }}, {{ "%.3f" % e.rr_high }}]{% else %}-{% endif %}</td>
<td>{{ fmt(e.coverage_m2 if board.task == "MidExplore" else e.success) }}</td>
{% if board.task != "MidExplore" %}<td>{{ fmt(e.spl) }}</td>{% endif %}<td>{{ fmt(e.mean_return) }}</td>
<td>{{ fmt(e.q_value) }}</td>
<td>{{ "yes" if e.significant else ("control" if ("#" ~ e.id) == board.control else "") }}</td>
<td>{{ e.seeds | length }}</td><td class="l">{{ e.created }}</td></tr>{% endfor %}
</tbody></table>{% for n in board.notes %}<p class="note">{{ n }}</p>{% endfor %}
<p>Benchmark version {{ version }}. JSON: <code>/api/boards/{{ board.task }}/{{ board.split }}</code></p>
{% endblock %}"""

SUBMISSION = """{% extends "base" %}{% block body %}
<table><tbody>{% for k, v in fields %}<tr><th class="l">{{ k }}</th><td class="l">{{ v }}</td></tr>{% endfor %}
</tbody></table>{% endblock %}"""

_environment = Environment(loader=DictLoader({"base": BASE, "index": INDEX, "board": BOARD, "submission": SUBMISSION}),
                           autoescape=select_autoescape(default=True, default_for_string=True))
_environment.globals["fmt"] = lambda v: "-" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))
_templates = {name: _environment.get_template(name) for name in ("index", "board", "submission")}


def index_page(boards: list[dict]) -> str:
    return _templates["index"].render(title="MidBench leaderboard", style=STYLE, root="", boards=boards)


def board_page(board: dict, version: str) -> str:
    return _templates["board"].render(title=f"{board['task']} ({board['split']})", style=STYLE, root="../",
                                      board=board, version=version)


def submission_page(submission: dict) -> str:
    fields = [(k, submission[k]) for k in ("id", "agent", "user", "task", "split", "seeds", "episodes",
                                            "mean_return_per_seed", "benchmark_version", "checksum", "created")]
    return _templates["submission"].render(title=f"Submission {submission['id']}: {submission['agent']}",
                                           style=STYLE, root="../", fields=fields)
