"""How a learned policy flies, kept apart from how it learns: one frozen dataclass.

:class:`FlightOptions` holds the decision interval and the fixed rules that may fly around a
learned actor (the radar shield, terminal homing: ``agents.pilots``). A checkpoint stores
the options its policy was trained with beside its :class:`~agents.learn.hparams.Hyperparameters`
(``flight`` in the archive and its sidecar, written only when an option is set, so the
checkpoints of runs without any stay byte for byte what they were); ``acs-agent`` and
``acs-eval`` fly with those unless their flags say otherwise, and say what flew.

Checkpoints and ``weights`` messages written before the split carry these fields among their
hyperparameters: :func:`split_flight` takes them out, so they still load. ``--set`` items of
``acs-train`` may name either kind of field; :func:`split_flight` routes them too.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

SHIELD_VERSIONS = (1, 2)
"""The radar shields ``shield_version`` can name (``agents.pilots.shield``)."""

LOOKAHEAD_M = 900.0
"""Default shield look-ahead: how far ahead a heading must be clear of every radar's disc,
about 26 s at 35 m/s (600 m gave 71 % success to the shipped 3-UAV policy over 200 episodes,
900 m 75.5 %)."""


@dataclass(frozen=True)
class FlightOptions:
    """How a learned policy flies (see the module doc); immutable, validated on construction."""

    action_repeat: int = 1
    """Decision interval M: the actors choose an action at the episode steps that are
    multiples of M and the command is held for M ticks; the trainer stores one transition per
    decision, its reward the sum of the M rewards. 1: a decision every tick (the paper).
    Feed-forward learners only."""
    shield_margin_m: float = 0.0
    """Radar shield (``agents.pilots.shield``): the agent turns any heading that would enter a
    radar's range plus this margin within the look-ahead onto the closest clear heading; the
    trainer stores the applied command. 0: off (the actors' commands go out unchanged)."""
    shield_version: int = 2
    """Which radar shield ``shield_margin_m`` turns on: 1 judges the commanded heading alone
    over the whole look-ahead; 2 also judges the heading the engine will really fly this tick
    on its way there (its turn-rate limit), and ends a heading's look-ahead where it finds an
    unfound target. A checkpoint saved before versions existed loads as 1."""
    shield_lookahead_m: float = LOOKAHEAD_M
    """How far ahead a heading must be clear of every radar's disc for the shield to let it
    pass (about 26 s at 35 m/s)."""
    homing_m: float = 0.0
    """Terminal homing (``agents.pilots.homing``): a UAV within this distance of its nearest
    unfound target flies straight at it (the shield, when on, still guards that heading).
    0: off, the actors fly every tick."""

    def __post_init__(self) -> None:
        for name in ("shield_margin_m", "shield_lookahead_m", "homing_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{name} must be a number, got {value!r}")
            object.__setattr__(self, name, float(value))   # 250 and 250.0 are one option
        if isinstance(self.action_repeat, bool) or self.action_repeat < 1:
            raise ValueError(f"action_repeat must be an integer >= 1, got {self.action_repeat}")
        for name in ("shield_margin_m", "homing_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")
        if not (math.isfinite(self.shield_lookahead_m) and self.shield_lookahead_m > 0):
            raise ValueError(f"shield_lookahead_m must be a finite number > 0, "
                             f"got {self.shield_lookahead_m}")
        if self.shield_version not in SHIELD_VERSIONS:
            raise ValueError(f"shield_version must be one of {SHIELD_VERSIONS}, "
                             f"got {self.shield_version}")

    @property
    def shielded(self) -> bool:
        """Whether the radar shield is on."""
        return self.shield_margin_m > 0

    @property
    def rules(self) -> tuple[str, ...]:
        """The fixed rules that fly around the actor: ``shield``, ``homing`` (may be empty)."""
        return tuple(name for name, on in (("shield", self.shielded),
                                           ("homing", self.homing_m > 0)) if on)

    def describe(self) -> str:
        """What flies, in words: "the actor alone", or the rules around it."""
        parts = []
        if self.shielded:
            parts.append(f"radar shield v{self.shield_version} ({self.shield_margin_m:g} m "
                         f"margin, {self.shield_lookahead_m:g} m look-ahead)")
        if self.homing_m > 0:
            parts.append(f"terminal homing within {self.homing_m:g} m")
        what = "the actor with " + " and ".join(parts) if parts else "the actor alone"
        if self.action_repeat > 1:
            what += f", deciding every {self.action_repeat} ticks"
        return what

    def to_dict(self) -> dict[str, Any]:
        """The options that differ from their defaults, as a JSON-serialisable dict (empty for
        a policy flown as the paper flies it); ``shield_version`` only with the shield on."""
        shield_fields = ("shield_version", "shield_lookahead_m")
        return {name: value for name, value in dataclasses.asdict(self).items()
                if (name == "shield_version" and self.shielded)
                or (value != _DEFAULTS[name] and (self.shielded or name not in shield_fields))}

    def report(self) -> dict[str, Any]:
        """Every option, for a report that says what flew (``shield`` and ``homing`` named)."""
        return {"shield": self.shielded, "shield_margin_m": self.shield_margin_m,
                "shield_version": self.shield_version if self.shielded else None,
                "shield_lookahead_m": self.shield_lookahead_m if self.shielded else None,
                "homing": self.homing_m > 0, "homing_m": self.homing_m,
                "action_repeat": self.action_repeat}

    def replace(self, **changes: Any) -> FlightOptions:
        """A copy with ``changes`` (None values are ignored)."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], saved: bool = False) -> FlightOptions:
        """Build from a mapping; missing keys take defaults, unknown keys raise ``ValueError``;
        an int is accepted where a float is expected, a bool never as a number. With
        ``saved`` (what a checkpoint or weights message recorded), a shield without a version
        is the first one: such files were written before shield versions existed."""
        unknown = sorted(set(values) - set(_DEFAULTS))
        if unknown:
            raise ValueError(f"unknown flight option(s) {unknown}; known: {sorted(_DEFAULTS)}")
        clean = {name: _coerce(name, value) for name, value in values.items()}
        if saved and clean.get("shield_margin_m", 0) > 0 and "shield_version" not in clean:
            clean["shield_version"] = 1
        return cls(**clean)


FLIGHT_FIELDS = tuple(f.name for f in dataclasses.fields(FlightOptions))
"""The names of every flight option."""
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(FlightOptions)}


def _coerce(name: str, value: Any) -> Any:
    kind = type(_DEFAULTS[name])
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"flight option {name!r} must be a number, got {value!r}")
    if kind is int and not isinstance(value, int):
        raise ValueError(f"flight option {name!r} must be an integer, got {value!r}")
    return kind(value)


def split_flight(values: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``values`` split into (the rest, the flight options among them): how hyperparameters
    saved before the split, and ``--set`` items, are read."""
    rest = {k: v for k, v in values.items() if k not in _DEFAULTS}
    flight = {k: v for k, v in values.items() if k in _DEFAULTS}
    return rest, flight
