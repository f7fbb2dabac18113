"""Pouring scenarios: versioned TOML files under ``scenes/scenarios/`` parsed into frozen dataclasses.

A scenario names the target and source containers, the liquid, the initial volumes, the pour plan (approach,
tilt, hold, return) or a static fill, the radar pose, the frame rate, the duration and the seed. Ids carry a
version suffix (``pour-basic-v1``) so that old results stay reproducible: change a scenario by adding a new
file, never by editing a released one.

    >>> sc = load_scenario("pour-basic-v1")
    >>> sc = load_scenario("static-fill-v1", overrides={"static.level_m": 0.03, "liquid.name": "milk"})

Every problem (unknown id, TOML syntax, missing or unknown key, wrong type, value out of range) raises
:class:`ScenarioError`, which names the file and the dotted key.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from radareye.errors import ConfigError

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenes" / "scenarios"

LIQUID_NAMES = ("water", "milk", "juice", "oil")
CONTAINER_MATERIALS = ("glass", "pet", "pp")
TILT_PROFILES = ("linear", "smooth", "flow")
#: Least time [s] a pour scenario runs after the retreat ends (duration_s is raised to fit the plan).
SETTLE_S = 0.3


class ScenarioError(ConfigError):
    """A scenario that cannot be used: names the file, the dotted key and the reason (line 0 = whole file)."""

    def __init__(self, path: str | Path, key: str, reason: str, line_no: int = 0) -> None:
        super().__init__(str(path), line_no, key, reason)


def _discover() -> dict[str, Path]:
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.toml"))}


#: Registered scenario ids -> their TOML files (every ``scenes/scenarios/<id>.toml``).
SCENARIOS: dict[str, Path] = _discover()


def list_scenarios() -> list[str]:
    """The registered scenario ids, sorted."""
    return sorted(SCENARIOS)


# ---------------------------------------------------------------------------------------------------------
# Dataclasses
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ContainerSpec:
    """An open cylinder: inner radius, inner height (bottom to rim), wall and bottom thickness [m], material."""

    inner_radius_m: float
    inner_height_m: float
    wall_thickness_m: float
    material: str
    bottom_thickness_m: float

    @property
    def cross_section_m2(self) -> float:
        return math.pi * self.inner_radius_m**2

    @property
    def capacity_ml(self) -> float:
        return self.cross_section_m2 * self.inner_height_m * 1e6


@dataclass(frozen=True)
class PourPlan:
    """What the arm does, on the scenario clock [s].

    ``kind`` is ``"pour"`` or ``"static"``. For a pour: wait ``start_s``, bring the upright source over the
    target in ``approach_s``, tilt to ``max_tilt_deg`` in ``tilt_s`` (``tilt_profile`` linear: constant
    rate; smooth: cosine ramp; flow: constant outflow, which needs the source's geometry and so is shaped by
    :class:`sim.scene.TiltProfile`, here a cosine ramp), hold for ``hold_s``, tilt back in ``return_s``
    (always a cosine ramp) and retreat in ``retreat_s``.
    ``lip_offset_m`` is the horizontal distance of the pouring lip from the target axis (towards the arm),
    ``lip_clearance_m`` the least height of the lip above the target rim, ``body_clearance_m`` the least
    height of the source and gripper above the rim wherever they are over the target. ``fill_level_m`` (optional)
    asks for a pour that ends at that target level: the scene then lowers the tilt (``max_tilt_deg`` is the
    most it may use) so that the fluid model, run along the plan, pours the volume the level needs (see
    :func:`sim.scene.solve_max_tilt_deg`). For a static capture
    (no arm motion, no source) ``static_level_m`` is the fixed level above the target's inner bottom.
    """

    kind: str
    start_s: float = 0.5
    approach_s: float = 1.5
    tilt_s: float = 4.0
    hold_s: float = 1.5
    return_s: float = 1.5
    retreat_s: float = 1.0
    max_tilt_deg: float = 75.0
    tilt_profile: str = "linear"
    lip_offset_m: float = 0.02
    lip_clearance_m: float = 0.02
    body_clearance_m: float = 0.015
    static_level_m: float = 0.0
    fill_level_m: float | None = None

    @property
    def tilt_start_s(self) -> float:
        return self.start_s + self.approach_s

    @property
    def hold_start_s(self) -> float:
        return self.tilt_start_s + self.tilt_s

    @property
    def return_start_s(self) -> float:
        return self.hold_start_s + self.hold_s

    @property
    def retreat_start_s(self) -> float:
        return self.return_start_s + self.return_s

    @property
    def end_s(self) -> float:
        return self.retreat_start_s + self.retreat_s

    def tilt_deg_at(self, t_s: float) -> float:
        """Commanded tilt of the source [deg] at scenario time ``t_s`` (0 = upright)."""
        if self.kind != "pour":
            return 0.0

        def ramp(u: float, smooth: bool = False) -> float:
            u = min(max(u, 0.0), 1.0)
            return 0.5 - 0.5 * math.cos(math.pi * u) if smooth or self.tilt_profile != "linear" else u

        if t_s < self.tilt_start_s:
            return 0.0
        if t_s < self.hold_start_s:
            return self.max_tilt_deg * ramp((t_s - self.tilt_start_s) / self.tilt_s)
        if t_s < self.return_start_s:
            return self.max_tilt_deg
        if t_s < self.retreat_start_s:
            return self.max_tilt_deg * (1.0 - ramp((t_s - self.return_start_s) / self.return_s, smooth=True))
        return 0.0


@dataclass(frozen=True)
class RadarPose:
    """Radar mount: height of the antenna above the target's inner bottom [m], lateral offset of the antenna
    from the target axis in world x, y [m], and tilt of the boresight away from straight down [deg] about
    the radar's x axis (the RX array axis)."""

    height_m: float
    offset_x_m: float = 0.0
    offset_y_m: float = 0.0
    tilt_deg: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """One pouring (or static-fill) capture, fully specified. See the module docstring."""

    id: str
    description: str
    duration_s: float
    frame_rate_hz: float
    seed: int
    target: ContainerSpec
    liquid: str
    target_initial_level_m: float
    source: ContainerSpec | None
    source_initial_volume_ml: float
    pour: PourPlan
    radar: RadarPose
    path: str = "<memory>"

    @property
    def radar_height_m(self) -> float:
        """Radar height above the target's inner bottom [m]."""
        return self.radar.height_m

    @property
    def container_radius_m(self) -> float:
        """Inner radius of the target container [m]."""
        return self.target.inner_radius_m

    @property
    def frame_period_s(self) -> float:
        return 1.0 / self.frame_rate_hz

    @property
    def n_frames(self) -> int:
        return int(round(self.duration_s * self.frame_rate_hz))

    @property
    def is_static(self) -> bool:
        return self.pour.kind == "static"

    @property
    def target_initial_volume_ml(self) -> float:
        return self.target.cross_section_m2 * self.target_initial_level_m * 1e6


# ---------------------------------------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------------------------------------

_TOP_KEYS = {"id", "description", "kind", "duration_s", "frame_rate_hz", "seed"}
_TABLES = {"target", "source", "liquid", "pour", "static", "radar"}
_CONTAINER_KEYS = {
    "inner_radius_m",
    "inner_height_m",
    "wall_thickness_m",
    "material",
    "bottom_thickness_m",
    "initial_level_m",
    "initial_volume_ml",
}
_POUR_KEYS = {
    "start_s",
    "approach_s",
    "tilt_s",
    "hold_s",
    "return_s",
    "retreat_s",
    "max_tilt_deg",
    "tilt_profile",
    "lip_offset_m",
    "lip_clearance_m",
    "body_clearance_m",
    "fill_level_m",
}
_ALLOWED = {
    "target": _CONTAINER_KEYS - {"initial_volume_ml"},
    "source": _CONTAINER_KEYS - {"initial_level_m"},
    "liquid": {"name"},
    "pour": _POUR_KEYS,
    "static": {"level_m"},
    "radar": {"height_m", "offset_x_m", "offset_y_m", "tilt_deg"},
}


class _Reader:
    """Typed access to the raw TOML dict that raises ScenarioError naming the file and the dotted key."""

    def __init__(self, raw: dict[str, Any], path: str) -> None:
        self.raw = raw
        self.path = path

    def fail(self, key: str, reason: str) -> ScenarioError:
        return ScenarioError(self.path, key, reason)

    def table(self, name: str, required: bool = True) -> dict[str, Any] | None:
        if name not in self.raw:
            if required:
                raise self.fail(name, "missing table")
            return None
        value = self.raw[name]
        if not isinstance(value, dict):
            raise self.fail(name, f"expected a table, got {type(value).__name__}")
        return value

    def get(self, table: dict[str, Any], key: str, kind: type, default: Any = ..., prefix: str = "") -> Any:
        dotted = f"{prefix}.{key}" if prefix else key
        if key not in table:
            if default is ...:
                raise self.fail(dotted, "missing key")
            return default
        value = table[key]
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise self.fail(dotted, f"expected a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                raise self.fail(dotted, f"not finite: {value!r}")
            return value
        if kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise self.fail(dotted, f"expected an integer, got {value!r}")
            return value
        if kind is str:
            if not isinstance(value, str):
                raise self.fail(dotted, f"expected a string, got {value!r}")
            return value
        raise TypeError(kind)

    def positive(self, table: dict[str, Any], key: str, prefix: str, default: Any = ..., zero_ok: bool = False):
        value = self.get(table, key, float, default, prefix)
        if value is None:
            return None
        if value < 0 or (value == 0 and not zero_ok):
            raise self.fail(f"{prefix}.{key}", f"must be {'>= 0' if zero_ok else '> 0'}, got {value}")
        return value

    def choice(self, table: dict[str, Any], key: str, options: tuple[str, ...], prefix: str, default: Any = ...):
        value = self.get(table, key, str, default, prefix)
        if value not in options:
            raise self.fail(f"{prefix}.{key}", f"unknown value {value!r}; expected one of {', '.join(options)}")
        return value

    def check_keys(self) -> None:
        for key, value in self.raw.items():
            if key in _TABLES:
                if not isinstance(value, dict):
                    raise self.fail(key, f"expected a table, got {type(value).__name__}")
                for sub in value:
                    if sub not in _ALLOWED[key]:
                        raise self.fail(
                            f"{key}.{sub}", f"unknown key; expected one of {', '.join(sorted(_ALLOWED[key]))}"
                        )
            elif key not in _TOP_KEYS:
                raise self.fail(key, "unknown key")


def _container(r: _Reader, name: str) -> ContainerSpec:
    t = r.table(name)
    assert t is not None
    wall = r.positive(t, "wall_thickness_m", name)
    spec = ContainerSpec(
        inner_radius_m=r.positive(t, "inner_radius_m", name),
        inner_height_m=r.positive(t, "inner_height_m", name),
        wall_thickness_m=wall,
        material=r.choice(t, "material", CONTAINER_MATERIALS, name),
        bottom_thickness_m=r.positive(t, "bottom_thickness_m", name, default=wall),
    )
    return spec


def apply_overrides(raw: dict[str, Any], overrides: Mapping[str, Any], path: str) -> dict[str, Any]:
    """Return a copy of the raw TOML dict with dotted-key overrides set (``{"liquid.name": "milk"}``).

    A key must name a known table key (see the scenario files); the value is validated like the file's.
    """
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in raw.items()}
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        if len(parts) == 1:
            if parts[0] not in _TOP_KEYS:
                raise ScenarioError(path, dotted, "unknown override key")
            out[parts[0]] = value
        elif len(parts) == 2 and parts[0] in _TABLES and parts[1] in _ALLOWED[parts[0]]:
            out.setdefault(parts[0], {})
            if not isinstance(out[parts[0]], dict):
                raise ScenarioError(path, parts[0], "expected a table")
            out[parts[0]][parts[1]] = value
        else:
            raise ScenarioError(path, dotted, "unknown override key")
    # An override of the static level turns a scenario into a static one only if it says so via ``kind``.
    return out


def parse_scenario(raw: dict[str, Any], path: str = "<memory>") -> Scenario:
    """Validate a raw scenario dict (as TOML gives it) into a :class:`Scenario`. Raises ScenarioError."""
    r = _Reader(raw, path)
    r.check_keys()
    sid = r.get(raw, "id", str)
    kind = r.choice(raw, "kind", ("pour", "static"), "", default="pour")
    duration_s = r.positive(raw, "duration_s", "")
    frame_rate_hz = r.positive(raw, "frame_rate_hz", "", default=50.0)
    seed = r.get(raw, "seed", int, default=0)
    target = _container(r, "target")
    t_raw = r.table("target")
    assert t_raw is not None
    level0 = r.positive(t_raw, "initial_level_m", "target", default=0.0, zero_ok=True)
    liquid_t = r.table("liquid", required=False) or {}
    liquid = r.choice(liquid_t, "name", LIQUID_NAMES, "liquid", default="water")
    radar_t = r.table("radar")
    assert radar_t is not None
    radar = RadarPose(
        height_m=r.positive(radar_t, "height_m", "radar"),
        offset_x_m=r.get(radar_t, "offset_x_m", float, 0.0, "radar"),
        offset_y_m=r.get(radar_t, "offset_y_m", float, 0.0, "radar"),
        tilt_deg=r.get(radar_t, "tilt_deg", float, 0.0, "radar"),
    )
    if abs(radar.tilt_deg) >= 60:
        raise r.fail("radar.tilt_deg", f"must be within +/-60 deg, got {radar.tilt_deg}")
    if radar.height_m <= target.inner_height_m:
        raise r.fail("radar.height_m", f"radar ({radar.height_m} m) must be above the rim ({target.inner_height_m} m)")

    if kind == "static":
        st = r.table("static")
        assert st is not None
        static_level = r.positive(st, "level_m", "static", zero_ok=True)
        if static_level > target.inner_height_m:
            raise r.fail("static.level_m", f"{static_level} m is above the rim ({target.inner_height_m} m)")
        plan = PourPlan(kind="static", static_level_m=static_level)
        source: ContainerSpec | None = None
        src_ml = 0.0
        level0 = static_level
    else:
        source = _container(r, "source")
        s_raw = r.table("source")
        assert s_raw is not None
        src_ml = r.positive(s_raw, "initial_volume_ml", "source", zero_ok=True)
        if src_ml > source.capacity_ml:
            raise r.fail("source.initial_volume_ml", f"{src_ml} ml exceeds the capacity {source.capacity_ml:.1f} ml")
        p = r.table("pour")
        assert p is not None
        d = PourPlan(kind="pour")
        plan = PourPlan(
            kind="pour",
            start_s=r.positive(p, "start_s", "pour", d.start_s, zero_ok=True),
            approach_s=r.positive(p, "approach_s", "pour", d.approach_s),
            tilt_s=r.positive(p, "tilt_s", "pour", d.tilt_s),
            hold_s=r.positive(p, "hold_s", "pour", d.hold_s, zero_ok=True),
            return_s=r.positive(p, "return_s", "pour", d.return_s),
            retreat_s=r.positive(p, "retreat_s", "pour", d.retreat_s),
            max_tilt_deg=r.positive(p, "max_tilt_deg", "pour", d.max_tilt_deg),
            tilt_profile=r.choice(p, "tilt_profile", TILT_PROFILES, "pour", d.tilt_profile),
            lip_offset_m=r.get(p, "lip_offset_m", float, d.lip_offset_m, "pour"),
            lip_clearance_m=r.positive(p, "lip_clearance_m", "pour", d.lip_clearance_m),
            body_clearance_m=r.positive(p, "body_clearance_m", "pour", d.body_clearance_m),
            fill_level_m=r.positive(p, "fill_level_m", "pour", None),
        )
        if plan.fill_level_m is not None and plan.fill_level_m > target.inner_height_m:
            raise r.fail("pour.fill_level_m", f"{plan.fill_level_m} m is above the rim ({target.inner_height_m} m)")
        if plan.max_tilt_deg > 120:
            raise r.fail("pour.max_tilt_deg", f"must be <= 120 deg, got {plan.max_tilt_deg}")
        if abs(plan.lip_offset_m) >= target.inner_radius_m:
            raise r.fail("pour.lip_offset_m", "the lip must be over the target's opening (|offset| < inner radius)")
        # a plan that outlasts the duration (e.g. a slower tilt swept by an override) extends the capture to
        # the end of the retreat plus SETTLE_S, so that a pour is never cut short
        duration_s = max(duration_s, round(plan.end_s + SETTLE_S, 6))
    if level0 > target.inner_height_m:
        raise r.fail("target.initial_level_m", "above the rim")
    return Scenario(
        id=sid,
        description=r.get(raw, "description", str, default=""),
        duration_s=duration_s,
        frame_rate_hz=frame_rate_hz,
        seed=seed,
        target=target,
        liquid=liquid,
        target_initial_level_m=level0,
        source=source,
        source_initial_volume_ml=src_ml,
        pour=plan,
        radar=radar,
        path=path,
    )


def load_scenario(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Load a registered scenario id (``pour-basic-v1``) or a path to a ``.toml`` file.

    ``overrides`` maps dotted keys to values (``{"liquid.name": "oil", "static.level_m": 0.03}``), applied
    before validation. Raises :class:`ScenarioError` naming the file and key on any problem.
    """
    key = str(name_or_path)
    if key in SCENARIOS:
        path = SCENARIOS[key]
    elif key.endswith(".toml") or Path(key).exists():
        path = Path(key)
    else:
        known = ", ".join(list_scenarios()) or "(none)"
        raise ScenarioError(SCENARIO_DIR / f"{key}.toml", "id", f"unknown scenario {key!r}; known: {known}")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(path, "", f"cannot read: {exc.strerror or exc}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        line = getattr(exc, "lineno", 0) or 0  # Python >= 3.14; older ones only say it in the message
        found = re.search(r"at line (\d+)", str(exc))
        if not line and found:
            line = int(found.group(1))
        raise ScenarioError(path, "", f"TOML syntax: {exc}", line_no=line) from None
    if overrides:
        raw = apply_overrides(raw, overrides, str(path))
    sc = parse_scenario(raw, str(path))
    if key in SCENARIOS and sc.id != path.stem:
        raise ScenarioError(path, "id", f"id {sc.id!r} does not match the file name {path.stem!r}")
    return sc
