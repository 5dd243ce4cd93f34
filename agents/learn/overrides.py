"""``--set key=value`` overrides of a run's settings for CLIs: hyperparameters and flight
options.

Values are read as JSON (``64``, ``0.5``, ``true``) and fall back to the raw string
(``algo=mardpg``). A key names a field of :class:`~agents.learn.hparams.Hyperparameters` or
of :class:`~agents.learn.flight.FlightOptions` (how the policy flies while it is trained);
unknown keys and wrong types are refused by their ``from_dict``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

from agents.learn.flight import FlightOptions, split_flight
from agents.learn.hparams import Hyperparameters


class RunSettings(NamedTuple):
    """What a training run is set up with."""

    hparams: Hyperparameters
    """How it learns."""
    flight: FlightOptions
    """How its policy flies while it learns."""


def parse_sets(items: Iterable[str]) -> dict[str, Any]:
    """``["batch_size=64", ...]`` -> ``{"batch_size": 64, ...}``; ``ValueError`` if malformed."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set needs key=value, got {item!r}")
        try:
            out[key.strip()] = json.loads(text)
        except json.JSONDecodeError:
            out[key.strip()] = text
    return out


def resolve(algo: str, overrides: Mapping[str, Any],
            base: Mapping[str, Any] | None = None,
            base_flight: Mapping[str, Any] | None = None) -> RunSettings:
    """``base`` (e.g. a checkpoint's hyperparameters, else defaults) and ``base_flight`` with
    ``overrides`` (either kind of key) and ``algo`` applied; refuses an ``algo`` override that
    contradicts ``algo``, and a decision interval for a recurrent learner."""
    if overrides.get("algo", algo) != algo:
        raise ValueError(f"--set algo={overrides['algo']} contradicts --algo {algo}")
    if base is not None and base.get("algo", algo) != algo:
        raise ValueError(f"the checkpoint was trained with {base['algo']}, not {algo}")
    base_rest, base_legacy = split_flight(base or {})
    rest, flight = split_flight(overrides)
    hparams = Hyperparameters.from_dict({**base_rest, **rest, "algo": algo})
    saved = FlightOptions.from_dict({**base_legacy, **(base_flight or {})}, saved=True)
    options = FlightOptions.from_dict({**saved.to_dict(), **flight})
    if algo == "mardpg" and options.action_repeat != 1:
        raise ValueError("mardpg does not support action_repeat > 1 (its LSTM steps every "
                         "tick); use maddpg")
    return RunSettings(hparams, options)
