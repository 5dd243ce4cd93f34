"""The ``jsbsim`` engine (``--engine jsbsim``): the built-in engine with every UAV flown by
JSBSim's flight dynamics (see :mod:`sim_server.engines.jsbsim_flight`) instead of the
kinematic model. Radars, targets, sensing, rewards, observations and resets are the built-in
engine's own code.
"""

from __future__ import annotations

import dataclasses

import jsbsim
import numpy as np

from sim_server.config import Scenario, load_scenario
from sim_server.engine import AcsEngine
from sim_server.engines.jsbsim_flight import J3CUB, Airframe, JsbsimMovement

ENGINE_NAME = "jsbsim"
"""``info.engine`` of this engine."""
FDM_RATE_HZ = 60.0
"""JSBSim integration (and autopilot) rate, steps per simulated second."""


class JsbsimEngine(AcsEngine):
    """:class:`AcsEngine` whose UAVs are JSBSim FDMs (``airframe`` at ``rate_hz``)."""

    def __init__(self, scenario: Scenario, n_worlds: int = 1, airframe: Airframe = J3CUB,
                 rate_hz: float = FDM_RATE_HZ) -> None:
        movement = JsbsimMovement(scenario, airframe, rate_hz)
        super().__init__(scenario, n_worlds, movement=movement)
        details = {**self.info.details, "aircraft": airframe.model,
                   "fdm_rate_hz": movement.rate_hz, "jsbsim_version": jsbsim.__version__,
                   "v_initial": movement.v_initial,
                   "scenario_speed_range": [scenario.uav.v_min, scenario.uav.v_max],
                   "altitude_hold": "ENU plane at flight_altitude_m, as ellipsoidal height"}
        self.info = dataclasses.replace(self.info, engine=ENGINE_NAME, v_min=movement.v_min,
                                        v_max=movement.v_max, details=details)

    def hold_command(self) -> tuple[np.ndarray, np.ndarray]:
        """Current ground speed (within the commandable range) and course of every UAV."""
        speed, direction = super().hold_command()
        return np.clip(speed, self.info.v_min, self.info.v_max), direction


def make_engine(scenario: str, agents: int | None, worlds: int) -> JsbsimEngine:
    """:class:`JsbsimEngine` on a built-in scenario name or TOML path (``wargame``...)."""
    return JsbsimEngine(load_scenario(scenario, agents=agents), n_worlds=worlds)
