"""`--robot.type=baat_sim`: a driver-free simulated robot for `lerobot-rollout` (docs/deployment.md).

LeRobot 0.6.1 ships no robot that runs without hardware or downloads (`unitree_g1`'s simulation needs
`unitree_sdk2py` and a hub env; `make_robot_from_config`'s `mock_robot` imports LeRobot's own test suite,
which the wheel does not ship). This one is found the way LeRobot finds plugin robots
(`make_device_from_device_class`: the config class name without "Config", in this package).
"""

from lerobot_baat.benchmark.sim_robot.baat_sim import BAATSim
from lerobot_baat.benchmark.sim_robot.config_baat_sim import BAATSimConfig

__all__ = ["BAATSim", "BAATSimConfig"]
