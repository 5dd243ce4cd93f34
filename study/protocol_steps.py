"""The steps of the worked example of docs/protocol.md (section 10), as text.

Everything a step shows (bytes, byte counts, decoded values, the ECEF check of section 5) is
computed from a :class:`~study.protocol_capture.Capture`, and each sentence that states a
fact about the capture checks it first (:func:`claim` raises
:class:`~study.protocol_capture.CaptureError` when the server no longer behaves so).
"""

from __future__ import annotations

import itertools
import json
import math
from typing import Any

import numpy as np

from study import doc_client
from study.msgpack_dump import (
    WIDTH,
    Entry,
    annotated,
    array,
    hex_of,
    map_entries,
    number,
    values,
    wrap,
    wrapped_json,
)
from study.protocol_capture import (
    AGENT,
    EXAMPLE_FLAGS,
    EXAMPLE_RUN,
    SIM,
    Capture,
    CaptureError,
)

FRAME_HEAD = ("protocol", "kind", "sim", "run", "seq", "tick", "time_s", "obs", "events",
              "applied")
"""Entries of frame 0 its hex dump shows."""
SHOWN_TRUTH = (("uav", ("enu", "lla", "ecef", "vel_enu", "status")), ("radar", ("enu", "range_m")),
               ("target", ("enu", "found")))
"""Truth arrays the decoded frame 0 shows."""


def claim(holds: Any, what: str) -> None:
    """Raise :class:`CaptureError` unless what the text is about to say holds."""
    if not holds:
        raise CaptureError(f"the example's text no longer holds: {what}")


def code(lines: list[str], lang: str = "") -> str:
    """A fenced block."""
    return "\n".join([f"```{lang}", *lines, "```"])


def literal(value: Any) -> str:
    """A decoded scalar as an annotation shows it."""
    return "nil" if value is None else json.dumps(value)


def note(entry: Entry, remarks: dict[str, str] | None = None) -> str:
    """``"key": value`` for one hex dump line, with the float width and any remark."""
    text = f"{json.dumps(entry.key)}: "
    if isinstance(entry.value, list):
        text += json.dumps(entry.value)
    elif isinstance(entry.value, float):
        text += f"{entry.value!r} (float{32 if entry.value_bytes[0] == 0xCA else 64})"
    elif isinstance(entry.value, dict):
        text += f"map of {len(entry.value)}"
    else:
        text += literal(entry.value)
    extra = (remarks or {}).get(entry.key)
    return f"{text} {extra}" if extra else text


def events_block(events: list[dict[str, Any]]) -> str:
    """``"events": [...]``, one event a line."""
    lines = ['"events": [']
    for n, event in enumerate(events):
        sub = wrapped_json(event, start=1, indent=2)
        sub[-1] += "," if n < len(events) - 1 else "]"
        lines += [" " + sub[0], *sub[1:]]
    return code(lines, "json")


def labelled(label: str, a: Any, remark: str = "") -> list[str]:
    """``label <dtype [shape]> values`` (or the values alone for a list or a row), wrapped
    between rows, continued under the first row; ``remark`` after it where it fits."""
    text = array(a) if isinstance(a, np.ndarray) and a.ndim > 1 else values(a)
    head = f"{label} {text[:text.index('> ') + 2] if text.startswith('<') else ''}"
    body = text[len(head) - len(label) - 1:]
    depth = len(body) - len(body.lstrip("["))
    lines = wrap(head + body, len(head) + depth - 1)
    if remark and len(lines[-1]) + 3 + len(remark) <= WIDTH:
        lines[-1] += "   " + remark
    elif remark:
        lines.append(" " * len(head) + remark)
    return lines


def server_command(flags: tuple[str, ...]) -> str:
    """The ``acs-server`` command line of a capture's server."""
    return " ".join(["acs-server", *flags, "--sim", SIM])


def decoded(cap: Capture) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The info message and frames 0..4, decoded."""
    return (doc_client.unpack(cap.info, "info"),
            [doc_client.unpack(frame, "frame") for frame in cap.frames])


# -- the steps ------------------------------------------------------------------------------

def intro(info: dict[str, Any]) -> str:
    """What the section is and how it was made."""
    k, n, r, t = (info["n_worlds"], len(info["agents"]), info["n_radars"], info["n_targets"])
    return (
        f"A real session against `{server_command(EXAMPLE_FLAGS)}` (K = {k}, N = {n}, R = {r},"
        f" T = {t}, D = {info['observation']['size']}), captured with a client written only "
        "against this document (`study/doc_client.py`: zenoh, msgpack and numpy). This section"
        " is generated: `python -m study.protocol_example` starts the servers, runs the "
        "sessions and rewrites it, and `tests/test_protocol_example.py` fails when a byte or a"
        " number here differs from what the server sends. The run id is new on every start; "
        f"it is shown as the fixed example id `{EXAMPLE_RUN}` ({len(EXAMPLE_RUN)} characters,"
        " like every run id, so every byte count stays true). Arrays are shown decoded as "
        "`<dtype [shape]> values`; numbers are rounded for print, the bytes are exact.")


def step_connect(cap: Capture) -> list[str]:
    """Step 1: the subscribers, the publisher and the liveliness sample."""
    claim(cap.alive_key == f"acs/{SIM}/alive/{EXAMPLE_RUN}", "the first token is the run's")
    return [
        "**1. Connect** in client mode to the server's endpoint (JSON5 of "
        "[section 1](#1-transport-zenoh-1x)). Declare first, so that no frame is missed: a "
        f"subscriber on `acs/{SIM}/frame`, a subscriber on `acs/{SIM}/error`, a publisher on "
        f"`acs/{SIM}/cmd/{AGENT}` with congestion control BLOCK, and a liveliness subscriber "
        f"on `acs/{SIM}/alive/*` with history, which at once gets a `PUT` sample keyed "
        f"`{cap.alive_key}`: the server is up, serving run `{EXAMPLE_RUN}`."]


def step_info(cap: Capture, info: dict[str, Any]) -> list[str]:
    """Step 2: the ``info`` reply."""
    return [
        f"**2. Query `acs/{SIM}/info`** (no payload). The reply ({len(cap.info)} bytes, keyed "
        f"`{cap.info_key}`), decoded:", code(wrapped_json(info), "json")]


def obs_lines(frame: dict[str, Any], info: dict[str, Any]) -> list[str]:
    """``obs[0, 0]`` field by field, as ``info.observation`` lays it out."""
    label = f"obs[0, 0] ({info['agents'][0]}): ["
    row, start, lines = frame["obs"][0, 0], 0, []
    for f in info["observation"]["fields"]:
        part = row[start:start + f["size"]]
        start += f["size"]
        for i in range(0, len(part), 4):
            text = ", ".join(f"{number(x):>10}" for x in part[i:i + 4])
            lines.append((text + ("," if start < len(row) or i + 4 < len(part) else " ]"),
                          f"{f['name']} ({f['unit']})" if i == 0 else ""))
    width = max(len(t) for t, _ in lines)
    return [(label if n == 0 else " " * len(label)) + f"{t:<{width}}   {remark}".rstrip()
            for n, (t, remark) in enumerate(lines)]


def frame0_decoded(frame: dict[str, Any], info: dict[str, Any]) -> list[str]:
    """Frame 0 decoded: flags, one UAV's observation, the truth arrays."""
    flags = "  ".join(f"{name} {values(frame[name])}"
                      for name in ("terminated", "truncated", "episode", "episode_step", "reset"))
    lines = [f"tick {frame['tick']}, time_s {frame['time_s']!r}, reward {array(frame['reward'])}",
             flags, *obs_lines(frame, info)]
    for entity, names in SHOWN_TRUTH:
        for name in names:
            lines += labelled(f"{entity}.{name}".ljust(13), frame[entity][name])
    left_out = [f"{entity}.{n}" for entity, names in SHOWN_TRUTH for n in frame[entity]
                if n not in names]
    lines.append(f"events {json.dumps(frame['events'])}, applied {literal(frame['applied'])}"
                 + (f"   ({', '.join(left_out)} left out)" if left_out else ""))
    return lines


def ecef_check(frame: dict[str, Any], info: dict[str, Any]) -> str:
    """Section 5's transform worked on the first UAV."""
    origin, enu = info["origin"], frame["uav"]["enu"][0, 0]
    ecef0 = doc_client.enu_to_ecef(origin, np.zeros(3))
    ecef = doc_client.enu_to_ecef(origin, enu)
    claim(np.abs(ecef - frame["uav"]["ecef"][0, 0]).max() < 1e-3, "ENU -> ECEF of section 5")
    height, d = frame["uav"]["lla"][0, 0, 2], math.hypot(enu[0], enu[1])
    curvature = d * d / (2 * 6.37e6)
    claim(abs(height - origin["alt"] - enu[2] - curvature) < 0.01, "the height's curvature")
    triple = ", ".join
    return (
        "Check of [section 5](#5-coordinates-and-entity-state) on "
        f"`{info['agents'][0]}`: with the origin `({number(origin['lat'])}°, "
        f"{number(origin['lon'])}°, {number(origin['alt'])} m)`, "
        f"`ecef0 = ({triple(f'{x:.6f}' for x in ecef0)})` and `ecef0 + Rot · "
        f"({triple(number(x) for x in enu)}) = ({triple(f'{x:.6f}' for x in ecef)})`, the "
        f"frame's `uav.ecef[0, 0]`. Note the height {height:.2f} m: {number(origin['alt'])} + "
        f"{number(enu[2])} plus the curvature term `d² / (2 · 6.37e6)` = {curvature:.2f} m at "
        f"d = {d / 1000:.2f} km from the origin.")


def step_reset(cap: Capture, info: dict[str, Any], frame: dict[str, Any]) -> list[str]:
    """Step 3: the reset request and frame 0."""
    request = doc_client.decode(cap.reset_request)
    remarks = {"seq": f"(the start-up frame was seq {frame['seq'] - 1})"}
    return [
        f"**3. Query `acs/{SIM}/reset`** with this {len(cap.reset_request)}-byte payload, "
        f"`{json.dumps(request)}`:",
        code(annotated(cap.reset_request, note)),
        f"The reply is frame 0 ({len(cap.frames[0])} bytes, keyed `{cap.reset_key}`; the same "
        f"bytes also arrive on `acs/{SIM}/frame`). It begins and ends:",
        code(annotated(cap.frames[0], lambda e: note(e, remarks), FRAME_HEAD)),
        "Decoded:", code(frame0_decoded(frame, info)), ecef_check(frame, info)]


def step_command(cap: Capture, info: dict[str, Any]) -> list[str]:
    """Step 4: the command for tick 0."""
    command = doc_client.decode(cap.commands[0])
    speed = number(command["velocity"][0, 0])
    direction = ", ".join(number(x) for x in command["direction"][0, 0])
    claim((command["velocity"] == command["velocity"][0, 0]).all()
          and (command["direction"] == command["direction"][0, 0]).all(), "one set-point")
    return [
        f"**4. Publish a command for tick 0** on `acs/{SIM}/cmd/{AGENT}`: all "
        f"{len(command['uavs'])} UAVs at {speed} m/s in direction `({direction})` "
        f"({len(cap.commands[0])} bytes):", code(annotated(cap.commands[0], note))]


def reward_terms(before: dict[str, Any], after: dict[str, Any], info: dict[str, Any],
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Frame ``after``'s distance and progress terms (docs/scenarios.md) for world 0."""
    weights = info["details"]["reward"]

    def nearest(frame: dict[str, Any]) -> np.ndarray:
        gap = frame["target"]["enu"][0, None, :, :2] - frame["uav"]["enu"][0, :, None, :2]
        return np.where(before["target"]["found"][0], np.inf, np.hypot(*np.moveaxis(gap, -1, 0))
                        ).min(axis=-1)

    scale = weights["distance_scale_m"]
    return (-nearest(after) / scale,
            weights["progress_weight"] * (nearest(before) - nearest(after)) / scale)


def step_frame1(frames: list[dict[str, Any]], info: dict[str, Any], cap: Capture) -> list[str]:
    """Step 5: frame 1, its reward, and the flight toward the set-point."""
    f1, uav = frames[1], info["agents"][0]
    distance, progress = reward_terms(frames[0], f1, info)
    claim(np.abs(distance + progress - f1["reward"][0]).max() < 1e-5
          and not f1["uav"]["status"].any(), "frame 1's reward is distance plus progress")
    applied = f1["applied"]
    rows = [f"run {json.dumps(f1['run'])}, seq {f1['seq']}, tick {f1['tick']}, time_s "
            f"{f1['time_s']!r}, episode_step {values(f1['episode_step'])}, reset "
            f"{values(f1['reset'])}, events {json.dumps(f1['events'])}",
            *labelled("applied.velocity ", applied["velocity"]),
            *labelled("applied.direction", applied["direction"], "(normalised, up dropped)"),
            *labelled("applied.source   ", applied["source"]),
            *labelled("reward           ", f1["reward"]),
            *labelled("uav.enu[0, 0]    ", f1["uav"]["enu"][0, 0]),
            *labelled("uav.vel_enu      ", f1["uav"]["vel_enu"])]
    speeds = [math.hypot(*f["uav"]["vel_enu"][0, 0, :2]) for f in frames[1:4]]
    vel3 = frames[3]["uav"]["vel_enu"][0, 0]
    aim = np.degrees(np.arctan2(applied["direction"][0, 0, 1], applied["direction"][0, 0, 0]))
    moved = [np.abs(b["uav"]["enu"] - a["uav"]["enu"] - b["uav"]["vel_enu"] * info["dt"]).max()
             for a, b in itertools.pairwise(frames[:4])]
    claim(max(moved) < 1e-3, "positions advance by vel_enu · dt")
    tick0 = tick_entry(cap.commands[0])
    claim(all(c.replace(tick_entry(c), tick0) == cap.commands[0] for c in cap.commands[1:]),
          "the later commands differ from the first only in their tick")
    tick_bytes = [hex_of(tick_entry(c)) for c in cap.commands[1:3]]
    d, w = info["details"], info["details"]["reward"]
    return [
        f"**5. Frame 1 arrives on `acs/{SIM}/frame`** as soon as the server has it:",
        code(rows),
        f"Each reward is the distance term plus the progress term of `docs/scenarios.md` "
        f"(`progress_weight` {number(w['progress_weight'])}): for `{uav}`, "
        f"{number(distance[0])} (minus the km to its nearest unfound target) plus "
        f"{number(progress[0])} ({number(w['progress_weight'])} times the km the step closed), "
        f"{number(f1['reward'][0, 0])}.",
        f"The set-point is {number(applied['velocity'][0, 0])} m/s toward azimuth "
        f"atan2({number(applied['direction'][0, 0, 1])}, "
        f"{number(applied['direction'][0, 0, 0])}) = {aim:.2f}° from east, but the UAVs "
        f"accelerate at {number(d['accel_max'])} m/s² and turn at "
        f"{number(d['turn_rate_max_deg'])}°/s: `{uav}` flies at "
        f"{', '.join(number(s, 2) for s in speeds)} m/s in frames 1, 2, 3 (`vel_enu[0, 0]` of "
        f"frame 3 is `({', '.join(number(x, 2) for x in vel3)})`: {number(speeds[2], 2)} m/s "
        f"at {np.degrees(np.arctan2(vel3[1], vel3[0])):.2f}°), positions advancing by "
        f"`vel_enu · dt` each tick. Commands for ticks 1 and 2 (the same bytes with "
        f"`{tick_bytes[0]}`, `... {tick_bytes[1][-2:]}`) give frames 2 and 3."]


def tick_entry(command: bytes) -> bytes:
    """The ``tick`` entry's bytes of a command; the other bytes must be the tick-0 one's."""
    _, entries = map_entries(command)
    return next(e.key_bytes + e.value_bytes for e in entries if e.key == "tick")


def step_connect_to_frame1(cap: Capture) -> list[str]:
    """The intro and steps 1 to 5, paragraph by paragraph."""
    info, frames = decoded(cap)
    return [intro(info), *step_connect(cap), *step_info(cap, info),
            *step_reset(cap, info, frames[0]), *step_command(cap, info),
            *step_frame1(frames, info, cap)]
