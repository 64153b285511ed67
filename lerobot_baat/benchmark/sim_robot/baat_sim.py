"""`BAATSim`: a kinematic robot in memory, for running `lerobot-rollout` without hardware.

Its state is one position per motor, starting at 0; `send_action` moves each position `response` of the
way to the commanded value. Observations and actions are the `motor_i.pos` scalars LeRobot's rollout
routes to `observation.state` and from `action`. Every action received is kept (`actions`) and, with
`record_path`, appended to a JSON-lines file, so a rollout's executed actions can be checked afterwards.
It exercises the deployment plumbing (engines, queues, processors), not a task.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from lerobot.robots.robot import Robot

from lerobot_baat.benchmark.sim_robot.config_baat_sim import BAATSimConfig


class BAATSim(Robot):
    config_class = BAATSimConfig
    name = "baat_sim"

    def __init__(self, config: BAATSimConfig):
        super().__init__(config)
        self.config = config
        self.keys = [f"motor_{i}.pos" for i in range(config.num_motors)]
        self.position = np.zeros(config.num_motors, dtype=np.float64)
        self.actions: list[list[float]] = []
        self._connected = False

    @property
    def observation_features(self) -> dict:
        return dict.fromkeys(self.keys, float)

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(self.keys, float)

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self, calibrate: bool = True) -> None:
        self._connected = True

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def get_observation(self) -> dict:
        return {k: float(v) for k, v in zip(self.keys, self.position, strict=True)}

    def send_action(self, action: dict) -> dict:
        target = np.array([float(action[k]) for k in self.keys])
        if not np.isfinite(target).all():
            raise ValueError(f"baat_sim got a non-finite action {target.tolist()}")
        self.position += self.config.response * (target - self.position)
        self.actions.append(target.tolist())
        if self.config.record_path:
            with Path(self.config.record_path).open("a") as f:
                f.write(json.dumps({"step": len(self.actions) - 1, "action": target.tolist()}) + "\n")
        return {k: float(v) for k, v in zip(self.keys, target, strict=True)}

    def disconnect(self) -> None:
        self._connected = False
