"""Simulation environments shipped with the BAAT plugin (``--env.type=metaworld_state``)."""
