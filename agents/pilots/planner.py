"""A radar-aware planner: the scripted ceiling that learned policies are judged against.

It knows the layout (from the frame's entity truth: radar and target positions, radar ranges)
and flies every UAV along a shortest path that stays outside every radar's detection range
with a margin, within the flight limits:

- **Obstacles.** Each radar is a disc of its detection range plus ``margin_m``. The discs are
  circumscribed by regular polygons of ``sides`` vertices (so every polygon edge lies outside
  its disc); vertices inside another disc are dropped.
- **Roadmap.** The vertices and the targets form a visibility graph: two points are joined
  when the segment between them crosses no disc. Shortest distances from every target to every
  vertex (Dijkstra) are computed once per layout, at the episode start.
- **Each tick.** A UAV's cost to a target is the best ``|p - v| + dist(v, target)`` over the
  vertices ``v`` it sees (or the straight line, when clear); UAVs are assigned to unfound
  targets by :func:`scipy.optimize.linear_sum_assignment` on those costs (a UAV left over heads
  for its cheapest target), and each flies at the first vertex of its path at full speed,
  slowing to ``v_min`` for turns sharper than ``sharp_turn_deg`` so it turns tightly.
- **Recovery.** A UAV inside a disc's margin flies straight out of it first. A target no
  undetected path reaches is flown at directly; :attr:`RadarAwarePlanner.blocked_targets`
  counts the (world, episode, target) cases, so a report can say how often it happened.

Random layouts keep every target's surveillance disc outside every radar (docs/scenarios.md),
so a blocked target needs overlapping radars that enclose it or close a corridor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import dijkstra

from acs_bridge.engine import EngineInfo
from acs_bridge.messages import Frame
from agents.pilots.obs_view import ObservationView


def clear_segments(a: np.ndarray, b: np.ndarray, centres: np.ndarray,
                   radii: np.ndarray) -> np.ndarray:
    """Whether each segment ``a[..., :] -> b[..., :]`` (points (..., 2)) keeps a distance of at
    least ``radii`` (R,) from every centre (R, 2); returns (...) bool."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    rel = centres - a[..., None, :]                                  # (..., R, 2)
    length2 = np.maximum(np.einsum("...i,...i->...", d, d), 1e-12)[..., None]
    t = np.clip(np.einsum("...ri,...i->...r", rel, d) / length2, 0.0, 1.0)
    nearest = a[..., None, :] + t[..., None] * d[..., None, :]
    gap2 = np.sum((nearest - centres) ** 2, axis=-1)
    return np.all(gap2 >= radii ** 2, axis=-1)


@dataclass
class WorldPlan:
    """The roadmap of one layout: vertices around the discs and distances to every target."""

    centres: np.ndarray
    """(R, 2) radar positions, ENU metres."""
    radii: np.ndarray
    """(R,) disc radii: detection range plus margin."""
    vertices: np.ndarray
    """(V, 2) roadmap vertices outside every disc."""
    targets: np.ndarray
    """(T, 2) target positions."""
    to_target: np.ndarray
    """(T, V + T) shortest undetected distance from each target to each vertex and target
    (``inf``: not reachable)."""

    @classmethod
    def build(cls, centres: np.ndarray, ranges: np.ndarray, targets: np.ndarray,
              margin_m: float, sides: int) -> WorldPlan:
        """The roadmap of radars at ``centres`` with detection ``ranges`` and ``targets``."""
        radii = np.asarray(ranges, float) + margin_m
        angles = 2 * np.pi * np.arange(sides) / sides
        ring = np.stack([np.cos(angles), np.sin(angles)], axis=-1)      # (S, 2)
        outer = radii / np.cos(np.pi / sides) * (1 + 1e-6)              # polygon circumscribes
        vertices = (centres[:, None, :] + outer[:, None, None] * ring).reshape(-1, 2)
        inside = np.sum((vertices[:, None] - centres) ** 2, axis=-1) < radii ** 2
        vertices = vertices[~inside.any(axis=1)]
        nodes = np.concatenate([vertices, targets])
        visible = clear_segments(nodes[:, None, :], nodes[None, :, :], centres, radii)
        lengths = np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=-1)
        graph = np.where(visible, lengths, 0.0)    # 0: no edge, for csgraph's dense input
        np.fill_diagonal(graph, 0.0)
        v = len(vertices)
        to_target = dijkstra(graph, directed=False, indices=np.arange(v, v + len(targets)))
        return cls(centres, radii, vertices, targets, np.atleast_2d(to_target))

    def escape(self, position: np.ndarray) -> np.ndarray | None:
        """The outward direction from the disc ``position`` is inside, or None."""
        rel = position - self.centres
        depth = self.radii - np.linalg.norm(rel, axis=-1)
        if len(depth) == 0 or depth.max() <= 0:
            return None
        away = rel[int(np.argmax(depth))]
        norm = np.linalg.norm(away)
        return away / norm if norm > 1e-9 else np.array([1.0, 0.0])

    def costs(self, positions: np.ndarray, wanted: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """For UAVs at ``positions`` (M, 2) and target indices ``wanted`` (W,): path costs
        (M, W) and the first waypoint of each path (M, W, 2)."""
        nodes = np.concatenate([self.vertices, self.targets])
        seen = clear_segments(positions[:, None, :], nodes[None, :, :], self.centres,
                              self.radii)                                   # (M, V + T)
        hop = np.linalg.norm(positions[:, None, :] - nodes[None, :, :], axis=-1)
        total = np.where(seen[:, None, :], hop[:, None, :], np.inf) + \
            self.to_target[wanted][None, :, :]                               # (M, W, V + T)
        best = np.argmin(total, axis=-1)
        return np.take_along_axis(total, best[..., None], -1)[..., 0], nodes[best]


class RadarAwarePlanner:
    """Shortest undetected paths to assigned targets, for K worlds (see the module doc)."""

    NEEDS = ("target_found",)
    """Observation fields the planner reads (the rest comes from the frame's truth)."""

    def __init__(self, info: EngineInfo, margin_m: float = 200.0, sides: int = 32,
                 sharp_turn_deg: float = 60.0) -> None:
        self.view = ObservationView(info)
        missing = [name for name in self.NEEDS if name not in self.view.slices]
        if missing or "detection_range_m" not in info.details:
            raise ValueError(f"the planner needs observation fields {list(self.NEEDS)} and "
                             f"radar ranges; engine {info.engine!r} ({info.scenario}) lacks "
                             "them")
        self.v_min, self.v_max = info.v_min, info.v_max
        self.margin_m, self.sides = margin_m, sides
        self.cos_sharp = float(np.cos(np.radians(sharp_turn_deg)))
        self.plans: dict[int, tuple[int, WorldPlan]] = {}
        self.blocked_targets: set[tuple[int, int, int]] = set()
        """(world, episode, target) cases where no undetected path reached the target."""

    def forget(self) -> None:
        """Drop the cached plans (a new run began: its episode numbers start again)."""
        self.plans.clear()

    def _plan(self, frame: Frame, world: int) -> WorldPlan:
        episode = int(frame.state.episode[world])
        cached = self.plans.get(world)
        if cached is None or cached[0] != episode:
            radar, target = frame.state.radar, frame.state.target
            plan = WorldPlan.build(np.asarray(radar["enu"][world, :, :2], float),
                                   np.asarray(radar["range_m"][world], float),
                                   np.asarray(target["enu"][world, :, :2], float),
                                   self.margin_m, self.sides)
            self.plans[world] = cached = (episode, plan)
        return cached[1]

    def act_frame(self, frame: Frame, worlds: int | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
        """(K, N) speeds and (K, N, 3) ENU directions answering ``frame``; with ``worlds``,
        only the first ``worlds`` worlds are planned and the others get placeholder commands
        (east), for a caller that flies them otherwise."""
        uav = frame.state.uav
        positions = np.asarray(uav["enu"][..., :2], float)
        velocity = np.asarray(uav["vel_enu"][..., :2], float)
        found = self.view.get(frame.state.obs, "target_found")[:, 0] > 0.5     # (K, T)
        k, n = positions.shape[:2]
        heading = np.tile([1.0, 0.0], (k, n, 1))
        for world in range(k if worlds is None else min(worlds, k)):
            heading[world] = self._world_headings(frame, world, positions[world],
                                                  velocity[world], found[world])
        norm = np.linalg.norm(heading, axis=-1, keepdims=True)
        heading = np.where(norm > 1e-9, heading / np.maximum(norm, 1e-9), [1.0, 0.0])
        speed_now = np.linalg.norm(velocity, axis=-1)
        own = velocity / np.maximum(speed_now, 1e-9)[..., None]
        sharp = np.einsum("kni,kni->kn", own, heading) < self.cos_sharp
        speed = np.where(sharp, self.v_min, self.v_max)
        direction = np.zeros((k, n, 3))
        direction[..., :2] = heading
        return speed, direction

    def _world_headings(self, frame: Frame, world: int, positions: np.ndarray,
                        velocity: np.ndarray, found: np.ndarray) -> np.ndarray:
        """(N, 2) wanted headings of one world's UAVs."""
        headings = velocity.copy()
        wanted = np.flatnonzero(~found)
        if wanted.size == 0:
            return headings
        plan = self._plan(frame, world)
        cost, waypoint = plan.costs(positions, wanted)                   # (N, W), (N, W, 2)
        choice = self._assign(cost)
        for i, w in enumerate(choice):
            escape = plan.escape(positions[i])
            if escape is not None:
                headings[i] = escape
            elif np.isfinite(cost[i, w]):
                headings[i] = waypoint[i, w] - positions[i]
            else:
                self.blocked_targets.add((world, int(frame.state.episode[world]),
                                          int(wanted[w])))
                headings[i] = plan.targets[wanted[w]] - positions[i]
        return headings

    @staticmethod
    def _assign(cost: np.ndarray) -> np.ndarray:
        """For each UAV, the index (into the wanted targets) it flies to."""
        finite = np.where(np.isfinite(cost), cost, 1e12)
        rows, cols = linear_sum_assignment(finite)
        choice = np.argmin(finite, axis=1)        # leftover UAVs: their cheapest target
        choice[rows] = cols
        return choice
