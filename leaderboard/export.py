"""``midbench leaderboard export DIR``: the board as a static site (the server's pages and JSON)."""

from __future__ import annotations

import json
from pathlib import Path

from midbench.envs import splits

from .pages import board_page, index_page, submission_page
from .store import Store


def export_site(store: Store, directory: str | Path) -> list[Path]:
    directory = Path(directory)
    written = []

    def write(relative: str, text: str) -> None:
        path = directory / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        written.append(path)

    boards = store.boards()
    write("index.html", index_page(boards))
    for board in boards:
        write(f"boards/{board['task']}-{board['split']}.html", board_page(board, splits.benchmark_version()))
        write(f"api/boards/{board['task']}/{board['split']}.json", json.dumps(board, indent=1))
    for submission_id in store.submission_ids():
        submission = store.submission(submission_id)
        write(f"submissions/{submission_id}.html", submission_page(submission))
        write(f"api/submissions/{submission_id}.json", json.dumps(submission, indent=1))
    return written
