"""A learned policy as its flight options fly it: demonstrations, decision interval, homing,
shield.

:func:`with_options` is what ``acs-agent`` applies to every checkpoint or ``weights``
message it flies, with the flight options the policy was trained with
(:attr:`~agents.pilots.learned.LearnedPolicy.flight`) or those its flags give; anything else
that flies a checkpoint (``study.episode_pictures``) calls it too, so a policy is flown the
same way everywhere.
"""

from __future__ import annotations

import math

from acs_bridge.engine import EngineInfo
from agents.learn.flight import FlightOptions
from agents.pilots.decisions import FramePolicy, HeldCommands
from agents.pilots.demonstrations import DemonstrationMix
from agents.pilots.homing import TerminalHoming
from agents.pilots.learned import LearnedPolicy
from agents.pilots.shield import LOOKAHEAD_M, RadarShield


def with_options(policy: LearnedPolicy, info: EngineInfo, train: bool,
                 flight: FlightOptions | None = None) -> FramePolicy:
    """``policy`` flown with ``flight`` (default: the options it was trained with): with the
    planner on the demonstration worlds when training (``demo_worlds`` of its
    hyperparameters), its headings shielded from the radars (``shield_margin_m``,
    ``shield_version``), holding commands between decisions (``action_repeat``), and flying
    straight at a target once within ``homing_m`` of it (every tick, inside the shield);
    ``policy`` itself when no option is set."""
    demo_worlds = policy.learner.hparams.demo_worlds
    fly = flight if flight is not None else policy.flight
    flying: FramePolicy = policy
    if train and demo_worlds > 0:
        flying = DemonstrationMix(policy, info, demo_worlds)
    if fly.action_repeat > 1:
        flying = HeldCommands(flying, fly.action_repeat)
    if fly.homing_m > 0:
        flying = TerminalHoming(flying, fly.homing_m)
    if fly.shielded:   # outermost: every tick's command is shielded, held or not
        flying = shield_for(flying, fly.shield_margin_m, fly.shield_version, info,
                            fly.shield_lookahead_m)
    return flying


def shield_for(policy: FramePolicy, margin_m: float, version: int, info: EngineInfo,
               lookahead_m: float = LOOKAHEAD_M) -> RadarShield:
    """``policy`` behind radar shield ``version`` (``FlightOptions.shield_version``) of
    ``margin_m`` and ``lookahead_m``: version 2 takes the engine's turn rate and sensing
    range from ``info.details`` (a figure the engine does not report turns its part off)."""
    if version == 1:
        return RadarShield(policy, margin_m, info.v_min, lookahead_m)
    details = info.details
    turn_deg = _number(details.get("turn_rate_max_deg"))
    return RadarShield(policy, margin_m, info.v_min, lookahead_m,
                       turn_max_rad=math.radians(turn_deg) * info.dt,
                       sensing_m=_number(details.get("surveillance_range_m")))


def _number(value: object) -> float:
    """``value`` as a non-negative float, 0 when it is not a finite number."""
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    return float(value) if ok and math.isfinite(value) and value > 0 else 0.0
