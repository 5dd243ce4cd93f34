"""A radar shield: a wrapper that turns any policy's headings away from radar cover.

Shielding (Alshiekh et al. 2018, "Safe reinforcement learning via shielding") puts a
correction between a learned policy and the world: the policy proposes, the shield lets the
proposal through when it is safe and otherwise picks the safe action closest to it. Here an
action is unsafe when the UAV, flying the commanded heading, would enter a radar disc (the
radar's range plus ``margin_m``) within ``lookahead_m``. The candidates are the commanded
heading and, for every radar, the two headings that pass it at a tangent (a little wide); a
UAV already inside a disc gets the two headings along the disc's edge tilted outward. The
shield flies the command when no disc blocks it within the look-ahead, else the clear
candidate closest to the UAV's current heading (so the side it passes a radar on does not
flip from tick to tick), or, when every candidate is blocked, the one blocked latest. Speeds
pass unchanged, except that a forced turn sharper than 30 degrees is flown at ``v_min``.

That is version 1 (``Hyperparameters.shield_version``). It judged the command, not the flight:
the engine turns a UAV by at most its turn rate a tick, the short way round, so a policy that
commands nearly the opposite of its heading, alternately on either side (the shipped 3-UAV
policies do, near radars), flies straight on under commands that all point away from the
radar, and version 1 let 39 of 200 episodes be detected that way. Version 2 (the default)
adds two things: the command passes only if the heading the UAV will really fly this tick
(:func:`turned_toward`, given ``turn_max_rad``) is clear too; and a heading's look-ahead ends
where it enters the sensing range of an unfound target (:class:`Goals`, given ``sensing_m``),
so a target within the look-ahead of a radar's disc can be reached. On the shipped policies,
200 episodes in process: 69 % -> 80 % success (trained with the shield) and 75.5 % -> 85 %
(trained without it).

``Hyperparameters.shield_margin_m`` turns it on for a learned policy (0: off); the agent
applies it in training and evaluation alike, and since the trainer stores the command the
engine applied (``applied_direction`` of the frame), the learner learns from the shielded
actions it really flew. The shield knows the layout as the planner does (the frame's radar
truth), which is what the fully observed wargame shows every UAV anyway.
"""

from __future__ import annotations

import numpy as np

from acs_bridge.messages import Frame
from agents.learn.flight import LOOKAHEAD_M
from agents.pilots.decisions import FramePolicy, forget_wrapped

WIDE_RAD = np.radians(3.0)
"""How much wider than the exact tangent the passing headings are."""
EDGE_TILT_RAD = np.radians(30.0)
"""Outward tilt of the edge-following headings of a UAV inside a disc."""
GOAL_SENSING_SHARE = 0.8
"""A path counts as reaching a target when it passes within this share of the sensing range
(a little inside it, so that the turn rate's lag still brings the UAV within range)."""
SHARP_TURN_RAD = np.radians(30.0)
"""A forced heading this far from the UAV's velocity is flown at the slowest speed, where the
turn is tightest (as the planner does)."""


def shield_headings(pos: np.ndarray, heading: np.ndarray, own: np.ndarray,
                    centres: np.ndarray, radii: np.ndarray,
                    lookahead_m: float = LOOKAHEAD_M,
                    flown: np.ndarray | None = None,
                    goals: Goals | None = None) -> np.ndarray:
    """(K, N, 2) unit headings: ``heading`` (K, N, 2, unit) where clear of the discs
    (``centres`` (K, R, 2), ``radii`` (K, R)) for ``lookahead_m``, else the clear one closest
    to ``own`` (the UAV's current unit heading: the turn it is already in goes on, so the side
    it passes a radar on does not flip from tick to tick).

    ``flown`` (K, N, 2, unit), when given, is the heading the engine will fly this tick on its
    way to ``heading`` (its turn-rate limit): the command then passes only if that heading is
    clear too. ``goals``, when given, shortens the look-ahead of a heading to where it enters
    the sensing range of an unfound target: a path that finds a target before it reaches a
    disc is clear (the margin is left to turn away in)."""
    if centres.shape[1] == 0:
        return heading
    to_c = centres[:, None, :, :] - pos[:, :, None, :]                    # (K, N, R, 2)
    dist = np.linalg.norm(to_c, axis=-1)                                   # (K, N, R)
    rad = np.broadcast_to(radii[:, None, :], dist.shape)
    bearing = np.arctan2(to_c[..., 1], to_c[..., 0])
    outside = dist > rad
    half = np.where(outside, np.arcsin(np.clip(rad / np.maximum(dist, 1e-9), 0, 1)) + WIDE_RAD,
                    np.pi - (np.pi / 2 - EDGE_TILT_RAD))   # inside: edge headings, tilted out
    angles = np.concatenate([bearing + half, bearing - half], axis=-1)    # (K, N, 2R)
    candidates = np.concatenate(
        [heading[:, :, None, :], np.stack([np.cos(angles), np.sin(angles)], -1)], axis=2)
    room = _room(candidates, pos, to_c, dist, rad, lookahead_m, goals)    # (K, N, C)
    if flown is not None:
        room[..., 0] = np.minimum(room[..., 0], _room(flown[:, :, None, :], pos, to_c, dist,
                                                      rad, lookahead_m, goals)[..., 0])
    closeness = np.einsum("knci,kni->knc", candidates, own)
    clear = room > 1.0
    score = np.where(clear, 2.0 + closeness, room)                 # clear beats any blocked
    score[..., 0] = np.where(clear[..., 0], 4.0, score[..., 0])    # the command, when clear
    best = np.argmax(score, axis=-1)
    return np.take_along_axis(candidates, best[..., None, None], axis=2)[:, :, 0]


class Goals:
    """Where the unfound targets are, for a look-ahead that stops at a target's sensing
    range: ``xy`` (K, T, 2), ``unfound`` (K, T) bool, ``sensing_m`` the UAVs' range."""

    def __init__(self, xy: np.ndarray, unfound: np.ndarray, sensing_m: float) -> None:
        self.xy, self.unfound, self.sensing_m = xy, unfound, float(sensing_m)

    def reach(self, directions: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """(K, N, C) distance along each direction (K, N, C, 2) from ``pos`` (K, N, 2) to
        the sensing range of the first unfound target it passes (inf: none)."""
        to_t = self.xy[:, None, :, :] - pos[:, :, None, :]                 # (K, N, T, 2)
        along = np.einsum("knci,knti->knct", directions, to_t)            # (K, N, C, T)
        perp2 = np.einsum("knti,knti->knt", to_t, to_t)[:, :, None, :] - along ** 2
        s2 = (GOAL_SENSING_SHARE * self.sensing_m) ** 2
        entry = np.maximum(along - np.sqrt(np.maximum(s2 - perp2, 0.0)), 0.0)
        passes = (perp2 < s2) & (along > 0) & self.unfound[:, None, None, :]
        return np.where(passes, entry, np.inf).min(axis=-1)


def _room(directions: np.ndarray, pos: np.ndarray, to_c: np.ndarray, dist: np.ndarray,
          rad: np.ndarray, lookahead_m: float, goals: Goals | None) -> np.ndarray:
    """(K, N, C) clear distance along each direction over the distance it must be clear
    for (the look-ahead, or less to a target's sensing range): above 1 is clear."""
    need = np.full(directions.shape[:3], lookahead_m)
    if goals is not None:
        need = np.minimum(need, goals.reach(directions, pos))
    return _first_hit(directions, to_c, dist, rad, lookahead_m) / np.maximum(need, 1e-9)


def turned_toward(own: np.ndarray, wanted: np.ndarray, turn_max_rad: float) -> np.ndarray:
    """(..., 2) unit headings: ``own`` turned toward ``wanted`` (both unit) by at most
    ``turn_max_rad``, the short way round, as the engine turns a UAV in one tick."""
    cross = own[..., 0] * wanted[..., 1] - own[..., 1] * wanted[..., 0]
    dot = np.einsum("...i,...i->...", own, wanted)
    turn = np.clip(np.arctan2(cross, dot), -turn_max_rad, turn_max_rad)
    c, s = np.cos(turn), np.sin(turn)
    return np.stack([c * own[..., 0] - s * own[..., 1], s * own[..., 0] + c * own[..., 1]], -1)


def _first_hit(directions: np.ndarray, to_c: np.ndarray, dist: np.ndarray, rad: np.ndarray,
               lookahead_m: float) -> np.ndarray:
    """(K, N, C) distance along each direction (K, N, C, 2) to the first disc it enters
    (inf when none within reach); a UAV inside a disc is blocked by it at once unless the
    direction leads outward."""
    along = np.einsum("knci,knri->kncr", directions, to_c)                # (K, N, C, R)
    perp2 = dist[:, :, None, :] ** 2 - along ** 2
    r2 = rad[:, :, None, :] ** 2
    entry = along - np.sqrt(np.maximum(r2 - perp2, 0.0))
    crosses = (perp2 < r2) & (along > 0) & (entry >= 0)
    inside = (dist <= rad)[:, :, None, :]
    inward = inside & (along > 0)
    t = np.where(crosses & ~inside, entry, np.inf)
    return np.where(inward, 0.0, t).min(axis=-1)


class RadarShield:
    """``policy`` with its headings shielded from radar discs of range + ``margin_m``."""

    def __init__(self, policy: FramePolicy, margin_m: float, v_min: float,
                 lookahead_m: float = LOOKAHEAD_M, turn_max_rad: float = 0.0,
                 sensing_m: float = 0.0) -> None:
        if not margin_m > 0:
            raise ValueError(f"a shield margin must be positive, got {margin_m}")
        if not turn_max_rad >= 0:
            raise ValueError(f"a turn limit must not be negative, got {turn_max_rad}")
        self.policy, self.margin_m, self.lookahead_m = policy, float(margin_m), lookahead_m
        self.v_min = float(v_min)
        """Speed of a sharp turn the shield forced (the tightest turn the UAV can fly)."""
        self.turn_max_rad = float(turn_max_rad)
        """Largest heading change per tick (the engine's turn rate times dt): when positive,
        the command passes only if the heading the UAV will really fly this tick toward it
        is clear too; 0 judges the commanded heading alone."""
        self.sensing_m = float(sensing_m)
        """The UAVs' target sensing range: when positive, a heading that finds an unfound
        target before it reaches a disc is clear (:class:`Goals`); 0 looks the whole
        look-ahead ahead."""

    def forget(self) -> None:
        """Forget the wrapped policy's state (a new run began)."""
        forget_wrapped(self.policy)

    def act_frame(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """(K, N) speeds and (K, N, 3) ENU directions: the policy's, headings shielded."""
        speed, direction = self.policy.act_frame(frame)
        state = frame.state
        pos = np.asarray(state.uav["enu"][..., :2], float)
        centres = np.asarray(state.radar["enu"][..., :2], float)
        radii = np.asarray(state.radar["range_m"], float) + self.margin_m
        wanted = np.asarray(direction, float)[..., :2]
        norm = np.linalg.norm(wanted, axis=-1, keepdims=True)
        unit = np.where(norm > 1e-9, wanted / np.maximum(norm, 1e-9), [1.0, 0.0])
        vel = np.asarray(state.uav["vel_enu"][..., :2], float)
        own = vel / np.maximum(np.linalg.norm(vel, axis=-1, keepdims=True), 1e-9)
        flown = turned_toward(own, unit, self.turn_max_rad) if self.turn_max_rad > 0 else None
        goals = None
        if self.sensing_m > 0:
            target = state.target
            goals = Goals(np.asarray(target["enu"][..., :2], float),
                          ~np.asarray(target["found"], bool), self.sensing_m)
        safe = shield_headings(pos, unit, own, centres, radii, self.lookahead_m, flown, goals)
        shielded = np.zeros(np.shape(direction))
        shielded[..., :2] = safe
        overridden = np.einsum("kni,kni->kn", safe, unit) < 1.0 - 1e-9
        sharp = np.einsum("kni,kni->kn", safe, own) < np.cos(SHARP_TURN_RAD)
        slow = np.asarray(speed, float).copy()
        slow[overridden & sharp] = self.v_min
        return slow, shielded
