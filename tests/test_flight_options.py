"""Flight options live beside the hyperparameters: checkpoints saved before still load and fly
as before, the flags resolve into the options that fly, and a report says what flew."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from agents.learn.checkpoint import load_checkpoint, save_checkpoint, sidecar_path
from agents.learn.flight import FlightOptions
from apps.flight_flags import add_flight_arguments, flight_argv, flight_report, resolve_flight

ROOT = Path(__file__).resolve().parent.parent
LEGACY = ROOT / "policies" / "wargame3-maddpg-shield2-home1000-full" / "policy.pt"
"""Shipped before the split: its shield and homing are among its hyperparameters."""
PLAIN = ROOT / "policies" / "wargame3-maddpg" / "policy.pt"


def flags(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_flight_arguments(parser)
    return parser.parse_args(list(argv))


def test_a_checkpoint_saved_with_flight_options_among_its_hyperparameters_still_loads() -> None:
    saved = json.loads(sidecar_path(LEGACY).read_text())
    assert saved["hparams"]["homing_m"] == 1000.0 and "flight" not in saved
    ckpt = load_checkpoint(LEGACY)
    assert ckpt.flight == FlightOptions(shield_margin_m=250.0, shield_version=2,
                                        homing_m=1000.0)
    assert not hasattr(ckpt.hparams, "homing_m")


def test_a_checkpoint_without_flight_options_is_written_as_before(tmp_path: Path) -> None:
    ckpt = load_checkpoint(PLAIN)
    out = save_checkpoint(tmp_path / "p.pt", ckpt.learner, ckpt.hparams, ckpt.meta)
    assert "flight" not in json.loads(sidecar_path(out).read_text())
    assert load_checkpoint(out).flight == FlightOptions()


def test_flags_start_from_the_actor_alone_or_the_trained_options() -> None:
    trained = FlightOptions(action_repeat=4, shield_margin_m=250.0, homing_m=1000.0)
    alone = FlightOptions(action_repeat=4)
    assert resolve_flight(flags(), trained) == alone          # the default: the actor alone
    assert resolve_flight(flags("--flight", "trained"), trained) == trained
    training = flags()
    training.train = True                                     # acs-agent --train
    assert resolve_flight(training, trained) == trained
    assert resolve_flight(flags("--flight", "trained", "--homing", "0"), trained) == \
        FlightOptions(action_repeat=4, shield_margin_m=250.0)
    assert resolve_flight(flags("--shield", "300", "--shield-version", "1"), trained) == \
        FlightOptions(action_repeat=4, shield_margin_m=300.0, shield_version=1)
    args = flags("--flight", "actor", "--homing", "800", "--action-repeat", "2")
    assert flags(*flight_argv(args)) == args   # forwarded to acs-agent unchanged
    assert flight_argv(flags()) == []


@pytest.mark.parametrize("argv", [["--homing", "-1"], ["--shield", "nan"],
                                  ["--action-repeat", "0"], ["--flight", "shielded"],
                                  ["--shield-version", "3"]])
def test_bad_flight_flags_are_refused(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as done:
        flags(*argv)
    assert done.value.code == 2


def test_a_report_names_every_option_and_the_rules_in_force() -> None:
    report = flight_report(FlightOptions(shield_margin_m=250.0, homing_m=1000.0))
    assert report["shield"] is True and report["homing_m"] == 1000.0
    assert report["rules"] == ["shield", "homing"]
    alone = flight_report(FlightOptions())
    assert alone["rules"] == [] and alone["shield"] is False and alone["homing"] is False
    assert FlightOptions().describe() == "the actor alone"
