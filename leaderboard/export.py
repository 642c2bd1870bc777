"""``midbench leaderboard export DIR``: the board as a static site (the server's pages and JSON)."""

from __future__ import annotations

import json
from pathlib import Path

from midbench.envs import splits

from .curves import curves_png
from .pages import board_chart, board_page, has_chart, index_page, submission_page
from .store import Store


def export_site(store: Store, directory: str | Path) -> list[Path]:
    """Write the server's pages (index, boards, charts, submissions, curves) as a static site under
    ``directory``; returns the files written."""
    directory = Path(directory)
    written = []

    def write(relative: str, content: str | bytes) -> None:
        path = directory / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        written.append(path)

    boards = store.boards()
    write("index.html", index_page(boards))
    for board in boards:
        write(f"boards/{board['task']}-{board['split']}.html", board_page(board, splits.benchmark_version()))
        write(f"api/boards/{board['task']}/{board['split']}.json", json.dumps(board, indent=1))
        if has_chart(board):
            write(f"boards/{board['task']}-{board['split']}.png", board_chart(board))
    for submission_id in store.submission_ids():
        submission = store.submission(submission_id)
        write(f"submissions/{submission_id}.html", submission_page(submission))
        write(f"api/submissions/{submission_id}.json", json.dumps(submission, indent=1))
        rows = store.curves(submission_id)
        if rows is not None:
            write(f"submissions/{submission_id}-curves.png", curves_png(rows, f"submission {submission_id}"))
    return written
