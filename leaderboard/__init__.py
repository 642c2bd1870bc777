"""Leaderboard (results store, server, static export). Not built yet: see the issue tracker."""
