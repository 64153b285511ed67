"""Import shim named with LeRobot's plugin prefix so `register_third_party_plugins` finds BAAT."""

from lerobot_baat import *  # noqa: F401,F403
