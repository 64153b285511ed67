"""Baselines of this package's comparisons that LeRobot does not ship: `mlp_bc`, a plain MLP
behaviour-cloning floor registered as `--policy.type=mlp_bc`. (LeRobot's ACT and Diffusion Policy are used
as they are.)"""
