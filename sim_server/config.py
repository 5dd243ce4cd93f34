"""Scenario configuration: frozen dataclasses loaded from TOML, with unknown keys rejected.

A scenario file has one table per dataclass below (``[origin]``, ``[uav]``...); any key not
listed here, a wrong type or an impossible value is a :class:`ScenarioError` naming the file,
table and key. ``[family]`` names the scenario family (``sim_server.families``: observation
and reward) and holds that family's options, checked against its ``Options`` dataclass and
rules the same way. Built-in scenarios live in ``sim_server/scenarios/NAME.toml``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sim_server.families import DEFAULT_FAMILY, UnknownFamilyError, load_family

SCENARIO_DIR = Path(__file__).parent / "scenarios"
"""Folder of the built-in scenario files."""


class ScenarioError(ValueError):
    """A scenario file that cannot be used, with the reason."""


@dataclass(frozen=True)
class OriginConfig:
    """Where the scenario sits on the WGS84 ellipsoid (centre of the area, on the ground)."""

    lat: float = 40.45
    """Latitude of the area centre, degrees north."""
    lon: float = 115.95
    """Longitude of the area centre, degrees east."""
    alt: float = 500.0
    """Ellipsoidal height of the ground at the centre, metres."""


@dataclass(frozen=True)
class AreaConfig:
    """The square mission area, centred on the origin."""

    size_m: float = 10_000.0
    """Side of the square area, metres (the paper's 10 km)."""


@dataclass(frozen=True)
class UavConfig:
    """Red UAVs: count, flight envelope and sensor."""

    count: int = 3
    """Number of UAVs (N)."""
    altitude_m: float = 1_000.0
    """Fixed flight altitude above the origin's ground, metres (paper's assumption 3)."""
    v_min: float = 12.0
    """Minimum airspeed, m/s (a fixed-wing UAV cannot hover)."""
    v_max: float = 35.0
    """Maximum airspeed, m/s."""
    v_initial: float = 20.0
    """Airspeed at the start of an episode, m/s."""
    accel_max: float = 3.0
    """Largest change of airspeed, m/s per second."""
    turn_rate_max_deg: float = 15.0
    """Largest heading change, degrees per second."""
    surveillance_range_m: float = 300.0
    """A target within this horizontal distance of a UAV is found (an arrival)."""
    collision_range_m: float = 50.0
    """Two UAVs closer than this collide."""


@dataclass(frozen=True)
class RadarConfig:
    """Blue ground radar stations."""

    count: int = 4
    """Number of radars (R); 0 for no radars."""
    detection_range_m: float = 1_500.0
    """A UAV within this horizontal distance of a radar is detected."""


@dataclass(frozen=True)
class TargetConfig:
    """Static targets to be found."""

    count: int = 0
    """Number of targets (T); 0 means as many as UAVs."""
    min_start_distance_m: float = 2_000.0
    """No target is closer than this to any UAV's starting position."""


@dataclass(frozen=True)
class EpisodeConfig:
    """Episode timing."""

    max_steps: int = 1_000
    """Step limit; reaching it truncates the episode (the paper's 1000)."""
    dt: float = 1.0
    """Simulated seconds per step."""


@dataclass(frozen=True)
class RewardConfig:
    """Reward weights; see docs/scenarios.md for the formula."""

    distance_scale_m: float = 1_000.0
    """Distances in the reward are divided by this (1000: the reward is in kilometres)."""
    collision_penalty: float = 1.0
    """Subtracted per step while a UAV is in collision (paper's C = -1)."""
    detection_penalty: float = 1.0
    """Subtracted per step while a UAV is inside a radar's detection range."""
    arrival_bonus: float = 10.0
    """Added to a UAV's reward on the step it finds a target."""
    progress_weight: float = 0.0
    """Weight of the progress term: the step's decrease of the distance to the nearest unfound
    target, over ``distance_scale_m`` (0: off, the paper's reward)."""
    boundary_penalty: float = 0.0
    """Subtracted per step while a UAV is outside the mission area (0: off, as in the paper)."""
    route_distance: bool = False
    """Measure the distance and progress terms along routes that keep out of the radars
    (``sim_server.route_field``) instead of the straight line (false: the paper's distance)."""
    route_margin_m: float = 200.0
    """With ``route_distance``: metres beyond each radar's range that the routes keep clear."""
    proximity_penalty: float = 0.0
    """Subtracted per step for each radar, times how far the UAV is into the zone of
    ``proximity_margin_m`` beyond its range, in margins (1 at the range, more inside; 0: off)."""
    proximity_margin_m: float = 500.0
    """Width of the zone beyond each radar's range where ``proximity_penalty`` counts."""


@dataclass(frozen=True)
class FamilyConfig:
    """The scenario family and its options (the ``[family]`` table)."""

    name: str = DEFAULT_FAMILY
    """Family name: a key of ``sim_server.families.FAMILIES``, or a family module's dotted name."""
    options: Any = None
    """The family's ``Options`` (its other ``[family]`` keys); None: the family's defaults."""

    def __post_init__(self) -> None:
        options_type = load_family(self.name).Options
        if self.options is None:
            object.__setattr__(self, "options", options_type())
        elif not isinstance(self.options, options_type):
            raise TypeError(f"family {self.name!r} takes {options_type.__name__} options, "
                            f"got {type(self.options).__name__}")


@dataclass(frozen=True)
class Scenario:
    """A complete scenario: what the engine needs to generate and run episodes."""

    name: str
    """Scenario name, reported in ``info``."""
    description: str = ""
    """One-line description."""
    origin: OriginConfig = field(default_factory=OriginConfig)
    """Geodetic anchor."""
    area: AreaConfig = field(default_factory=AreaConfig)
    """Mission area."""
    uav: UavConfig = field(default_factory=UavConfig)
    """UAV settings."""
    radar: RadarConfig = field(default_factory=RadarConfig)
    """Radar settings."""
    target: TargetConfig = field(default_factory=TargetConfig)
    """Target settings."""
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    """Episode timing."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward weights."""
    family: FamilyConfig = field(default_factory=FamilyConfig)
    """Scenario family: observation and reward rules."""

    @property
    def n_targets(self) -> int:
        """T: the configured target count, or N when it is 0."""
        return self.target.count or self.uav.count


def _build(cls: type, table: Any, where: str) -> Any:
    """Build dataclass ``cls`` from a TOML table, rejecting unknown keys and wrong types."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{where} must be a table, got {type(table).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r}; allowed: {sorted(fields)}")
    values = {}
    for name, value in table.items():
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            values[name] = _build(hint, value, f"[{name}]")
        elif hint is float and isinstance(value, int | float) and not isinstance(value, bool):
            values[name] = float(value)
        elif isinstance(value, hint) and not (isinstance(value, bool) and hint is not bool):
            values[name] = value
        else:
            raise ScenarioError(f"{where}: {name!r} must be {hint.__name__}, got {value!r}")
    missing = [n for n, f in fields.items() if n not in values
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ScenarioError(f"{where}: missing key {missing[0]!r}")
    return cls(**values)


def _check(s: Scenario) -> None:
    """Raise :class:`ScenarioError` for the first impossible value in ``s``."""
    u = s.uav
    rules = [
        (-90 <= s.origin.lat <= 90, "[origin] lat must be within [-90, 90]"),
        (-180 <= s.origin.lon <= 180, "[origin] lon must be within [-180, 180]"),
        (s.area.size_m > 0, "[area] size_m must be positive"),
        (1 <= u.count <= 64, "[uav] count must be within [1, 64]"),
        (0 < u.v_min < u.v_max, "[uav] needs 0 < v_min < v_max"),
        (u.v_min <= u.v_initial <= u.v_max, "[uav] v_initial must be within [v_min, v_max]"),
        (u.accel_max > 0 and u.turn_rate_max_deg > 0, "[uav] accel_max and turn_rate_max_deg "
         "must be positive"),
        (u.surveillance_range_m > 0, "[uav] surveillance_range_m must be positive"),
        (u.collision_range_m >= 0, "[uav] collision_range_m must not be negative"),
        (u.altitude_m > 0, "[uav] altitude_m must be positive"),
        (s.target.min_start_distance_m >= 0, "[target] min_start_distance_m must not be "
         "negative"),
        (0 <= s.radar.count <= 64, "[radar] count must be within [0, 64]"),
        (s.radar.detection_range_m > 0, "[radar] detection_range_m must be positive"),
        (0 <= s.target.count <= 64, "[target] count must be within [0, 64]"),
        (s.episode.max_steps >= 1, "[episode] max_steps must be at least 1"),
        (s.episode.dt > 0, "[episode] dt must be positive"),
        (s.reward.distance_scale_m > 0, "[reward] distance_scale_m must be positive"),
        (s.reward.route_margin_m >= 0, "[reward] route_margin_m must not be negative"),
        (s.reward.proximity_margin_m > 0, "[reward] proximity_margin_m must be positive"),
    ]
    rules += load_family(s.family.name).rules(s)
    for ok, message in rules:
        if not ok:
            raise ScenarioError(message)
    tables = [(f.name, getattr(s, f.name)) for f in dataclasses.fields(s)]
    for name, sub in [*tables, ("family", s.family.options)]:
        if not dataclasses.is_dataclass(sub):
            continue
        for f in dataclasses.fields(sub):
            value = getattr(sub, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ScenarioError(f"[{name}] {f.name} must be finite, got {value}")


def _family(table: Any) -> FamilyConfig:
    """The ``[family]`` table: ``name`` (default :data:`DEFAULT_FAMILY`), then the options of
    that family, built like any other table."""
    if not isinstance(table, dict):
        raise ScenarioError(f"[family] must be a table, got {type(table).__name__}")
    options = dict(table)
    name = options.pop("name", DEFAULT_FAMILY)
    if not isinstance(name, str):
        raise ScenarioError(f"[family]: 'name' must be str, got {name!r}")
    try:
        family = load_family(name)
    except UnknownFamilyError as exc:
        raise ScenarioError(f"[family] {exc}") from None
    return FamilyConfig(name, _build(family.Options, options, "[family]"))


def parse_scenario(table: dict[str, Any], source: str = "<table>") -> Scenario:
    """Build and check a scenario from a parsed TOML table; errors name ``source``."""
    try:
        if not isinstance(table, dict):
            raise ScenarioError(f"scenario must be a table, got {type(table).__name__}")
        rest = {key: value for key, value in table.items() if key != "family"}
        scenario = _build(Scenario, rest, "scenario")
        if "family" in table:
            scenario = dataclasses.replace(scenario, family=_family(table["family"]))
        _check(scenario)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    return scenario


def load_scenario(name_or_path: str, agents: int | None = None) -> Scenario:
    """Load a built-in scenario by name or a TOML file by path; ``agents`` overrides N (and T)."""
    path = Path(name_or_path)
    if not path.suffix:
        path = SCENARIO_DIR / f"{name_or_path}.toml"
        if not path.exists():
            known = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
            raise ScenarioError(f"unknown scenario {name_or_path!r}; built-in ones: {known}")
    try:
        table = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None
    if agents is not None:
        table.setdefault("uav", {})["count"] = agents
        table.setdefault("target", {})["count"] = 0
    return parse_scenario(table, str(path))
