"""The agent's side of the sandbox (:mod:`midbench.sandbox`): ``python -m midbench.sandbox_host``.

Reads requests on stdin and answers on stdout (:func:`~midbench.sandbox.write_message`); the
agent's own prints go to stderr, so they cannot corrupt the answers. Requests: ``load`` (import the
agent file; answers its NAME, SEEDS, FEATURES and RESOLUTION), ``make`` (the agent of a seed;
answers whether it steps in batches), ``reset``, ``act`` and ``act_batch`` (answer the actions as
JSON integers). Whatever the agent raises is answered as an error naming the agent file's line,
as ``midbench evaluate`` reports it.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from .agents import AgentError, load_agent_file
from .sandbox import EPISODE_STARTS, read_message, write_message


def _actions(values) -> list[int]:
    """The agent's actions as JSON integers (what the harness checks against the action space)."""
    flat = list(np.asarray(values).reshape(-1)) if not isinstance(values, (list, tuple)) else list(values)
    return [int(a) if isinstance(a, (int, np.integer)) and not isinstance(a, bool) else repr(a)[:40] for a in flat]


class Host:
    def __init__(self):
        self.file, self.agents = None, {}

    def answer(self, header: dict, arrays: dict) -> dict:
        op = header.get("op")
        if op == "load":
            self.file = load_agent_file(header["file"])
            return {"name": self.file.name, "seeds": self.file.seeds, "features": self.file.features,
                    "resolution": self.file.resolution}
        seed = int(header["seed"])
        if op == "make":
            self.agents[seed] = agent = self.file.make(seed)
            return {"batched": callable(getattr(agent, "act_batch", None))}
        agent, what = self.agents[seed], header.get("what") or op
        if op == "reset":
            if callable(getattr(agent, "reset", None)):
                self.file.call(agent.reset, what)
            return {}
        if op == "act":
            return {"actions": _actions([self.file.call(lambda: agent.act(arrays), what)])}
        if op == "act_batch":
            starts = arrays.pop(EPISODE_STARTS)
            return {"actions": _actions(self.file.call(lambda: agent.act_batch(arrays, starts), what))}
        raise AgentError(f"unknown request {op!r}")


def main() -> None:
    replies = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # the agent's prints go to stderr
    sys.stdout = sys.stderr
    requests = sys.stdin.buffer
    host = Host()
    while True:
        try:
            header, arrays = read_message(requests)
        except EOFError:
            return
        try:
            write_message(replies, {"ok": True, **host.answer(header, arrays)})
        except AgentError as error:
            write_message(replies, {"ok": False, "error": str(error)})
        except Exception as error:  # the host's own failure (a bad request): report it, then stop
            write_message(replies, {"ok": False, "error": f"sandbox host: {type(error).__name__}: {error}"})
            return


if __name__ == "__main__":
    main()
