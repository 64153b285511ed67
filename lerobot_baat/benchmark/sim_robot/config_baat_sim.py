"""Configuration of the `baat_sim` robot (`--robot.type=baat_sim`)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.robots.config import RobotConfig


@RobotConfig.register_subclass("baat_sim")
@dataclass
class BAATSimConfig(RobotConfig):
    # Motors `motor_0.pos` ... : the observation (`observation.state`) and the action have this many dims.
    num_motors: int = 4
    # Each step the position moves this fraction of the way to the commanded one (1 = ideal position control).
    response: float = 1.0
    # A JSON-lines file that gets one line per action received ({"step", "action"}); None = keep them in memory only.
    record_path: str | None = None

    def __post_init__(self):
        if self.num_motors < 1:
            raise ValueError(f"baat_sim: num_motors must be >= 1, got {self.num_motors}")
        if not 0.0 < self.response <= 1.0:
            raise ValueError(f"baat_sim: response must be in (0, 1], got {self.response}")
