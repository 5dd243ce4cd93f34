"""The later steps of the worked example of docs/protocol.md (section 10), as text: refused
messages, the events they and the engine raise, the history and the size cap.

Like :mod:`study.protocol_steps`, every figure comes from the capture and every stated fact
is checked first.
"""

from __future__ import annotations

import json
from typing import Any

from study import doc_client
from study.msgpack_dump import hex_lines, values, wrapped_json
from study.protocol_capture import (
    AGENT,
    BIG_STRING,
    EVENTS_FLAGS,
    EVENTS_SEED,
    HISTORY_SELECTOR,
    MALFORMED,
    SIM,
    TIMEOUT_FLAGS,
    Capture,
)
from study.protocol_steps import claim, code, decoded, events_block


def error_of(payload: bytes) -> dict[str, Any]:
    """An error message, decoded."""
    return doc_client.unpack(payload, "error")


def step_version(cap: Capture) -> list[str]:
    """Step 6: a version-1 message and its error."""
    message, error = doc_client.decode(cap.version1), error_of(cap.version_error)
    claim(error["code"] == "version" and error["command_tick"] is None, "refused as version")
    return [
        f"**6. A message of another version.** With the server at tick {error['tick']}, "
        f"publish ({len(cap.version1)} bytes) a version-{message['protocol']} message, "
        f"`{json.dumps(message)}`:", code(hex_lines(cap.version1)),
        f"On `acs/{SIM}/error` comes ({len(cap.version_error)} bytes):",
        code([*hex_lines(cap.version_error), "", *wrapped_json(error)]),
        "(`command_tick` is nil: the message was refused before its fields were read.)"]


def step_malformed(cap: Capture) -> list[str]:
    """Step 7: bytes that are not msgpack, and the refusal events of the next frame."""
    error, frame4 = error_of(cap.malformed_error), decoded(cap)[1][4]
    refusals = [e for e in frame4["events"] if e["kind"] == "refused_command"]
    claim(error["code"] == "malformed" and error["agent"] == AGENT
          and error["command_tick"] is None, "refused as malformed, agent from the key")
    claim(refusals == frame4["events"] and [e["code"] for e in refusals]
          == ["version", "malformed"], "frame 4 carries the two refusals")
    return [
        f"**7. A malformed message**: the {len(MALFORMED)} bytes `{MALFORMED.hex(' ')}` (an "
        "array announced with 3 elements but only 2 given) give",
        code(wrapped_json(error)),
        f"(`agent` is the last chunk of the key, `cmd/{error['agent']}`, as for every refused "
        "command; the payload could not be read, so `command_tick` is nil). The server is still"
        f" at tick {error['tick']}; after the next valid command for tick {error['tick']}, "
        f"frame {frame4['tick']} carries:", events_block(frame4["events"])]


def engine_events(cap: Capture) -> list[str]:
    """The first event of each engine kind in the greedy run, and the timeout run's event."""
    lines = []
    for seen in cap.engine_events:
        label = f"tick {seen.tick}:".ljust(10)
        lines += [label + line if n == 0 else line for n, line in
                  enumerate(wrapped_json(seen.event, start=len(label), indent=len(label) + 1))]
        if seen.event["kind"] == "reset":
            world = seen.event["world"]
            lines.append(" " * len(label) + f"(the frame's reset {values(seen.reset)}, "
                         f"applied.source[{world}] {values(seen.source[world])})")
    timeout = doc_client.unpack(cap.timeout_frame, "frame")
    held = [e for e in timeout["events"] if e["kind"] == "command_timeout"]
    claim(len(held) == 1 and held == timeout["events"], "one command_timeout event")
    source = timeout["applied"]["source"][0]
    agents = decoded(cap)[0]["agents"]
    named = [uav for uav, s in zip(agents, source, strict=True) if s == 0]
    claim(held[0]["uavs"] == [uav for uav, s in zip(agents, source, strict=True) if s == 1],
          "the UAVs the event lists are those held")
    flags = " ".join(TIMEOUT_FLAGS[TIMEOUT_FLAGS.index("--command-timeout"):][:2])
    return [
        "**Engine events** from a longer run of the same scenario "
        f"(`{' '.join(EVENTS_FLAGS[-2:])}`, a reset with seed {EVENTS_SEED}, every UAV flown "
        "by the reference client with the policy of `acs-agent --policy greedy`): the first "
        "event of each kind, in the order they came, as they appear in `events`:", code(lines),
        f"and, from a run with `{flags}` in which the command for tick {held[0]['tick']} named "
        f"only {', '.join(f'`{uav}`' for uav in named)}, frame {timeout['tick']} carries "
        f"`applied.source` `{values(timeout['applied']['source'])}` and",
        code([json.dumps(held[0])], "json")]


def step_history(cap: Capture) -> list[str]:
    """Step 8: the history query."""
    history = doc_client.unpack(cap.history, "history")
    frames = [doc_client.unpack(f, "frame") for f in history["frames"]]
    claim(history["frames"] == cap.frames[:len(frames)], "the history holds the bytes published")
    last = decoded(cap)[1][-1]["seq"]
    claim(history["first"] == 0 and history["last"] == last, "the history holds every frame")
    shown = {k: v for k, v in history.items() if k != "frames"}
    text = json.dumps(shown)[:-1] + ', "frames": [' + ", ".join(
        f"<bin {len(f)}>" for f in history["frames"]) + "]}"
    seqs = " and ".join(str(f["seq"]) for f in frames)
    ticks = " and ".join(f"frame {f['tick']}" + (" of the reset" if f["applied"] is None else "")
                         for f in frames)
    return [
        f"**8. The history.** Query `acs/{SIM}/{HISTORY_SELECTOR}` (no payload). The reply "
        f"({len(cap.history)} bytes) is a `history` message holding frames `seq` {seqs} "
        f"({ticks}, as published: {' and '.join(str(len(f)) for f in history['frames'])} "
        "bytes):", code(wrap_history(text)),
        f"(`first` {history['first']} and `last` {history['last']}: the server holds every "
        f"frame it published so far, seq {history['first']}..{history['last']}.)"]


def wrap_history(text: str) -> list[str]:
    """The history reply's one-line text cut before ``"next"``."""
    cut = text.index('"next"')
    return [text[:cut].rstrip(), " " + text[cut:]]


def step_too_large(cap: Capture) -> list[str]:
    """Step 9: a payload over its cap."""
    error = error_of(cap.big_error)
    claim(error["code"] == "too_large" and len(error["reason"]) <= 256, "refused unread")
    return [
        f"**9. A payload over its cap.** A command whose `protocol` field is a "
        f"{BIG_STRING // 1_000_000} MB string ({cap.big_bytes:,} bytes in all) is refused "
        f"unread, with a {len(cap.big_error)}-byte error:", code(wrapped_json(error))]


def refusals_to_cap(cap: Capture) -> list[str]:
    """Steps 6 to 9 and the events, paragraph by paragraph."""
    return [*step_version(cap), *step_malformed(cap), *engine_events(cap),
            *step_history(cap), *step_too_large(cap)]

