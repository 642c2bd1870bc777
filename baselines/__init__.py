"""Baseline zoo (policy networks, PPO trainer, zoo configs). Not built yet: see the issue tracker."""
