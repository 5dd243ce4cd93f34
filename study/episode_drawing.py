"""Drawing the episode pictures: top-down panels of episode records, in a grid.

:func:`plot_episodes` turns rows of (label, episodes) into a PNG: the area, each radar's
detection disc, the targets (found or not), every UAV's track with its start, end and first
detection; each panel is titled with the evaluator's outcome (:func:`outcome_text`).
``study.episode_pictures`` flies the episodes (``study.episode_tracks`` records) and
writes the file.
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from study.episode_tracks import EpisodeTrack

UAV_COLOURS = ("tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:cyan")
"""Track colour of each UAV (red is the radars', green the found targets')."""


def outcome_text(track: EpisodeTrack) -> tuple[str, str]:
    """The episode's outcome in two parts: success and steps; targets found, UAVs detected."""
    n_targets = len(track.targets)
    if track.outcome is None:
        found, detected = int(track.found.sum()), len({s.uav for s in track.detections})
        head = f"cut at {track.steps} steps"
    else:
        found, detected = track.outcome.arrivals, track.outcome.detections
        head = (f"{'SUCCESS' if track.outcome.success else 'failed'} "
                f"in {track.outcome.steps} steps")
    uavs = "UAV" if detected == 1 else "UAVs"
    return head, f"{found}/{n_targets} targets found, {detected} {uavs} detected"


def view_half_km(tracks: list[EpisodeTrack], area_m: float) -> float:
    """Half the side of the square every panel shows, km: the area and a margin, widened
    to every track (a UAV may leave the area), the same for all panels."""
    reach = max(float(np.abs(t.track[..., :2]).max()) for t in tracks)
    return max(area_m / 2.0, reach) / 1000.0 + 0.2


def _draw_panel(ax: object, track: EpisodeTrack, area_m: float, view_km: float) -> None:
    """One episode from above, in km: the area, radar discs, targets, tracks, markers."""
    from matplotlib.patches import Circle, Rectangle

    half = area_m / 2000.0
    ax.add_patch(Rectangle((-half, -half), 2 * half, 2 * half, fill=False, ls="--", lw=0.8,
                           ec="0.5"))
    for centre, rng in zip(track.radars[:, :2] / 1000.0, track.ranges / 1000.0, strict=True):
        ax.add_patch(Circle(centre, rng, fc="tab:red", ec="darkred", alpha=0.18, lw=1.0))
        ax.plot(*centre, marker="^", ms=5, color="darkred", ls="none")
    track_km = track.track / 1000.0
    for uav in range(track_km.shape[1]):
        colour = UAV_COLOURS[uav % len(UAV_COLOURS)]
        ax.plot(track_km[:, uav, 0], track_km[:, uav, 1], color=colour, lw=1.4)
        ax.plot(*track_km[0, uav, :2], marker="s", ms=6, color=colour, mec="black", ls="none")
        ax.plot(*track_km[-1, uav, :2], marker="o", ms=4, color=colour, mec="black", mew=0.6,
                ls="none")
        seen = track.first_detection(uav)
        if seen is not None:
            ax.plot(*track_km[seen.step, uav, :2], marker="X", ms=11, color="red",
                    mec="black", mew=0.8, ls="none", zorder=5)
    for target, found in zip(track.targets[:, :2] / 1000.0, track.found, strict=True):
        ax.plot(*target, marker="*", ms=15, ls="none", zorder=4,
                color="limegreen" if found else "white", mec="darkgreen" if found else "black",
                mew=1.0)
    ax.set_xlim(-view_km, view_km)
    ax.set_ylim(-view_km, view_km)
    ax.set_aspect("equal")
    ax.grid(alpha=0.25)
    ax.tick_params(labelsize=7)


def _legend_handles(n_uavs: int) -> list[object]:
    """Proxy artists explaining every mark of the panels."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[object] = [
        Line2D([], [], color=UAV_COLOURS[i % len(UAV_COLOURS)], lw=2, label=f"UAV {i} track")
        for i in range(n_uavs)]
    handles += [
        Line2D([], [], marker="s", color="0.6", mec="black", ls="none", label="start"),
        Line2D([], [], marker="o", ms=4, color="0.6", mec="black", ls="none",
               label="where the episode ended"),
        Line2D([], [], marker="X", ms=10, color="red", mec="black", ls="none",
               label="first detected"),
        Patch(fc="tab:red", ec="darkred", alpha=0.3, label="radar detection range"),
        Line2D([], [], marker="*", ms=13, color="limegreen", mec="darkgreen", ls="none",
               label="target, found"),
        Line2D([], [], marker="*", ms=13, color="white", mec="black", ls="none",
               label="target, not found"),
        Line2D([], [], color="0.5", ls="--", lw=0.8, label="10 km area"),
    ]
    return handles


def plot_episodes(rows: list[tuple[str, list[EpisodeTrack]]], area_m: float = 10_000.0,
                  title: str = "") -> bytes:
    """PNG of a grid of top-down panels: one row per (label, episodes), one column per
    episode; each panel titled with the episode's outcome."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_cols = max(len(episodes) for _, episodes in rows)
    view_km = view_half_km([t for _, episodes in rows for t in episodes], area_m)
    fig, axes = plt.subplots(len(rows), n_cols, squeeze=False, layout="constrained",
                             figsize=(3.6 * n_cols + 0.8, 3.9 * len(rows) + 0.8))
    for r, (label, episodes) in enumerate(rows):
        for c in range(n_cols):
            ax = axes[r][c]
            if c >= len(episodes):
                ax.set_visible(False)
                continue
            _draw_panel(ax, episodes[c], area_m, view_km)
            head, tail = outcome_text(episodes[c])
            ax.set_title(f"layout {c + 1}: {head}\n{tail}", fontsize=8.5)
            if r == len(rows) - 1:
                ax.set_xlabel("east, km", fontsize=8)
            if c == 0:
                ax.set_ylabel(f"{label}\n\nnorth, km", fontsize=9)
    n_uavs = max(len(e.tracks[0]) for _, episodes in rows for e in episodes)
    fig.legend(handles=_legend_handles(n_uavs), loc="outside lower center", ncol=6,
               fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    plt.close(fig)
    return to_palette(buffer.getvalue())


def to_palette(png: bytes, colours: int = 256) -> bytes:
    """``png`` with a palette of ``colours`` colours: about a third of the bytes, looks the
    same (as ``scripts/viewer_screenshot.py`` keeps its picture small enough to commit)."""
    from PIL import Image

    out = io.BytesIO()
    Image.open(io.BytesIO(png)).convert("RGB").quantize(
        colors=colours, method=Image.Quantize.MEDIANCUT).save(out, format="PNG", optimize=True)
    return out.getvalue()
