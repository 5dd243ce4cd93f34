"""Route distances: how far a UAV must fly to each target while keeping out of the radars.

The reward option ``[reward] route_distance = true`` measures the distance and progress terms
along these routes instead of the straight line (docs/scenarios.md, Reward), so the shaping a
learner follows points round the radars instead of through them. Being potential-based, the
progress term keeps the task's optimal policies whatever the distance it is measured with
(Ng, Harada and Russell 1999); the metrics never read the reward.

For each world and target a distance field is computed when the world's layout is drawn:
shortest paths (Dijkstra) on a grid of :data:`CELL_M` cells covering the area and
:data:`PAD_M` around it, where each move costs its length times the mean cost factor of the
two cells it joins: 1 outside every radar disc (detection range plus ``route_margin_m``),
:data:`INSIDE_COST` inside one, so a path through a radar exists but is dear, and a UAV inside
a disc is pulled out of it. Moves go to the 16 neighbours of a cell (steps (1, 0), (1, 1) and
(2, 1) and their mirror images), which keeps a clear path within about 3 % of the straight
line. Each step, a UAV's distance is the field bilinearly interpolated at its position, plus
the straight distance to the grid where it is outside.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

CELL_M = 100.0
"""Grid spacing, metres."""
PAD_M = 2_000.0
"""Grid margin beyond the area's edges, metres."""
INSIDE_COST = 5.0
"""Cost factor of a metre flown inside a radar disc (1 outside)."""
MOVES = ((1, 0), (0, 1), (1, 1), (1, -1), (2, 1), (1, 2), (2, -1), (1, -2))
"""Grid steps (columns, rows) joined to every cell; their mirror images come with them."""


class RouteField:
    """Route distance fields of ``n_worlds`` worlds with ``n_targets`` targets each."""

    def __init__(self, area_size_m: float, radar_range_m: float, margin_m: float,
                 n_worlds: int, n_targets: int) -> None:
        self.origin = -(area_size_m / 2 + PAD_M)
        self.size = int(np.ceil((area_size_m + 2 * PAD_M) / CELL_M)) + 1
        self.radius = radar_range_m + margin_m
        m = self.size
        coords = self.origin + CELL_M * np.arange(m)
        self.cells = np.stack(np.meshgrid(coords, coords, indexing="xy"), -1).reshape(-1, 2)
        """(M*M, 2) cell centres, east/north, row-major by north."""
        heads, tails, lengths = [], [], []
        index = np.arange(m * m).reshape(m, m)
        for dx, dy in MOVES:
            rows = slice(max(0, -dy), m - max(0, dy))
            cols = slice(max(0, -dx), m - max(0, dx))
            src = index[rows, cols]
            dst = index[max(0, -dy) + dy:m - max(0, dy) + dy, max(0, -dx) + dx:m - max(0, dx) + dx]
            heads.append(src.ravel())
            tails.append(dst.ravel())
            lengths.append(np.full(src.size, CELL_M * np.hypot(dx, dy)))
        self._heads = np.concatenate(heads)
        self._tails = np.concatenate(tails)
        self._lengths = np.concatenate(lengths)
        self.fields = np.zeros((n_worlds, n_targets, m, m), np.float32)
        """(K, T, M, M) route distance of every cell to every target, metres."""

    def reset(self, worlds: np.ndarray, radar_xy: np.ndarray, target_xy: np.ndarray) -> None:
        """Recompute the fields of ``worlds`` from their layouts ((K, R, 2), (K, T, 2))."""
        for w in np.asarray(worlds, dtype=np.intp):
            self.fields[w] = self.world_fields(radar_xy[w], target_xy[w])

    def world_fields(self, radars: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """(T, M, M) route distances to each of ``targets`` (T, 2) past ``radars`` (R, 2)."""
        m = self.size
        if len(targets) == 0:
            return np.zeros((0, m, m), np.float32)
        cost = np.ones(m * m)
        if len(radars):
            d2 = ((self.cells[:, None, :] - radars[None, :, :]) ** 2).sum(-1)
            cost[(d2 <= self.radius ** 2).any(1)] = INSIDE_COST
        weights = self._lengths * 0.5 * (cost[self._heads] + cost[self._tails])
        graph = csr_matrix((weights, (self._heads, self._tails)), shape=(m * m, m * m))
        nearest = self._cell_of(targets)
        offset = np.hypot(*(targets - self.cells[nearest]).T)
        dist = dijkstra(graph, directed=False, indices=nearest)
        return (dist + offset[:, None]).reshape(-1, m, m).astype(np.float32)

    def distances(self, pos: np.ndarray) -> np.ndarray:
        """(K, N, T) float64 route distances of UAVs at ``pos`` (K, N, 2) to every target."""
        m = self.size
        grid = (pos - self.origin) / CELL_M
        clamped = np.clip(grid, 0.0, m - 1.0)
        outside = np.hypot(*((grid - clamped) * CELL_M).transpose(2, 0, 1))
        low = np.minimum(np.floor(clamped).astype(np.intp), m - 2)
        frac = clamped - low
        k = np.arange(pos.shape[0])[:, None, None]
        t = np.arange(self.fields.shape[1])[None, None, :]
        x0, y0 = low[..., 0, None], low[..., 1, None]
        fx, fy = frac[..., 0, None], frac[..., 1, None]
        f = self.fields
        value = ((1 - fy) * ((1 - fx) * f[k, t, y0, x0] + fx * f[k, t, y0, x0 + 1])
                 + fy * ((1 - fx) * f[k, t, y0 + 1, x0] + fx * f[k, t, y0 + 1, x0 + 1]))
        return value + outside[..., None]

    def _cell_of(self, xy: np.ndarray) -> np.ndarray:
        """Index of the grid cell nearest each point of ``xy`` (P, 2)."""
        col_row = np.clip(np.rint((xy - self.origin) / CELL_M), 0, self.size - 1).astype(np.intp)
        return col_row[:, 1] * self.size + col_row[:, 0]
