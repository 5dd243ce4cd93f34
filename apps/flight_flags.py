"""The flight flags of ``acs-agent``, ``acs-eval`` and ``acs-demo``: what flies around the actor.

A learned policy flies with :class:`~agents.learn.flight.FlightOptions`. ``--flight`` picks
where they start from: ``actor`` (the default: the actor alone, no radar shield and no
terminal homing; its decision interval is kept, since the actor was trained deciding that
often) or ``trained`` (the options the checkpoint or the trainer's weights record: the
policy flies as it was trained, fixed rules included; the default of ``acs-agent --train``,
whose trainer decides how training flies). ``--shield MARGIN_M``, ``--shield-version``,
``--shield-lookahead``, ``--homing M`` and ``--action-repeat M`` then set single options on
top (``--shield 0`` and ``--homing 0`` turn a rule off). :func:`resolve_flight` is the one
place that turns the flags into the options that fly, so a launcher that forwards the flags
(:func:`flight_argv`) can report what its agent flew without asking it.
"""

from __future__ import annotations

import argparse
from typing import Any

from agents.learn.flight import SHIELD_VERSIONS, FlightOptions
from launch.cli import non_negative_float, positive_float, positive_int

FLIGHT_BASES = ("trained", "actor")
"""What ``--flight`` takes."""
DEFAULT_FLIGHT = "actor"
"""``--flight`` when not given (but for ``acs-agent --train``: ``trained``)."""

_OVERRIDES = {"shield": "shield_margin_m", "shield_version": "shield_version",
              "shield_lookahead": "shield_lookahead_m", "homing": "homing_m",
              "action_repeat": "action_repeat"}
"""Flag destination -> the flight option it sets."""


def add_flight_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--flight`` and the single-option flags (see the module doc)."""
    g = parser.add_argument_group("flight (learned policies)")
    g.add_argument("--flight", choices=FLIGHT_BASES, default=None,
                   help=f"actor: the actor alone, no shield, no homing (default: "
                   f"{DEFAULT_FLIGHT}); trained: with the shield, homing and decision "
                   "interval the policy was trained with (the default with --train)")
    g.add_argument("--shield", type=non_negative_float, default=None, metavar="MARGIN_M",
                   help="radar shield with this margin in metres on top of --flight (0: off)")
    g.add_argument("--shield-version", type=int, choices=SHIELD_VERSIONS, default=None,
                   help="which radar shield --shield turns on (default: 2, or as trained)")
    g.add_argument("--shield-lookahead", type=positive_float, default=None, metavar="M",
                   help="metres ahead a heading must be clear of every radar's disc")
    g.add_argument("--homing", type=non_negative_float, default=None, metavar="M",
                   help="terminal homing: a UAV within M metres of its nearest unfound target "
                   "flies straight at it (0: off)")
    g.add_argument("--action-repeat", type=positive_int, default=None, metavar="M",
                   help="decide every M ticks, holding the command between (default: as "
                   "trained)")


def resolve_flight(args: argparse.Namespace, trained: FlightOptions) -> FlightOptions:
    """The options that fly: ``trained`` or the actor alone (``--flight``), then the single
    options the flags set; ``ValueError`` for a combination the options refuse."""
    chosen = args.flight or ("trained" if getattr(args, "train", False) else DEFAULT_FLIGHT)
    base = trained if chosen == "trained" else FlightOptions(action_repeat=trained.action_repeat)
    changes = {option: getattr(args, dest) for dest, option in _OVERRIDES.items()}
    return base.replace(**changes)


def flight_argv(args: argparse.Namespace) -> list[str]:
    """The flight flags of ``args`` as command-line items, to forward to ``acs-agent``."""
    out = [] if args.flight is None else ["--flight", args.flight]
    for dest in _OVERRIDES:
        value = getattr(args, dest)
        if value is not None:
            out += [f"--{dest.replace('_', '-')}", f"{value:g}" if isinstance(value, float)
                    else str(value)]
    return out


def flight_report(flight: FlightOptions) -> dict[str, Any]:
    """The ``flight`` map of a report: every option, and ``rules`` naming those in force."""
    return {**flight.report(), "rules": list(flight.rules)}
