"""The leaderboard: a results store (``store``), each board's ranking (``board``), its pages and
charts (``pages``), attached learning curves (``curves``), the web app (``server``) and the static
export (``export``)."""
