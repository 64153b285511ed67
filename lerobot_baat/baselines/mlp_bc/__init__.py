"""A plain single-step MLP behaviour-cloning policy, ``--policy.type=mlp_bc``: the comparison's floor.

Its own sub-package because LeRobot's factory derives the modeling and processor module paths from
the config class's module by replacing ``configuration_`` (``configuration_mlp_bc`` ->
``modeling_mlp_bc`` / ``processor_mlp_bc``). Importing ``lerobot_baat.baselines.mlp_bc.configuration_mlp_bc``
registers the type; ``--policy.discover_packages_path=lerobot_baat.baselines.mlp_bc`` does the same on the CLI.
"""
