"""A leaderboard server of the tests' own: ``midbench leaderboard serve`` in its own process on a
free loopback port, with the calls the tests make of it."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, db: str | Path, daily_cap: int = 5, verified_cap: int = 2, reference: Path | None = None):
        self.db, self.port = db, free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.process = subprocess.Popen(
            [sys.executable, "-m", "midbench.cli", "leaderboard", "serve", "--db", str(db), "--port", str(self.port),
             "--daily-cap", str(daily_cap), "--verified-cap", str(verified_cap),
             *(["--reference", str(reference)] if reference else [])],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        deadline = time.time() + 60
        while time.time() < deadline:
            try:
                if httpx.get(self.url + "/index.html", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.2)
        self.kill()
        raise RuntimeError("the leaderboard server did not start: " + self.process.stderr.read().decode())

    def submit(self, body: bytes, token: str | None):
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.post(self.url + "/api/submissions", content=body, headers=headers, timeout=120)

    def kill(self):
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()
