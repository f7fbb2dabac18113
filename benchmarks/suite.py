"""Benchmark suites as data: ``benchmarks/suites/NAME.toml`` -> :class:`Suite` -> a list of :class:`TrialSpec`.

A suite file names its synthesizer, trackers, seeds and one or more ``[[group]]`` tables. Each group is a set
of *cases* (points of a sweep, or one case) run for every seed; a (case, seed) pair is one independent trial
that streams frames in memory (scene -> synthesizer -> pipeline -> every tracker). The file format::

    name = "quick"                       # must match the file name
    description = "..."
    synth = "analytic"                   # default synthesizer (sim.echo.base.SYNTHESIZERS)
    trackers = ["physics", "peak"]       # default trackers (radareye.track registry)
    seeds = 2                            # default seeds per case; trial seeds are base_seed + 0..seeds-1
    base_seed = 1000
    lock_threshold_cm = 2.0              # optional: error above which a frame counts as lock lost
    extra_metrics = ["name"]             # optional: hooks of benchmarks.metrics.METRIC_HOOKS

    [[group]]
    name = "static"                      # unique within the suite, [a-z0-9-]
    role = "static-fill"                 # static-fill | pour | sweep: which figures use it
    scenario = "static-fill-v1"          # sim.scenario id
    duration_s = 1.0                     # optional: cap the scenario's duration [s]
    seeds = 1                            # optional: overrides the suite default
    save_spectra = true                  # optional: keep range-time profiles and a few spectra (Fig. 2/3)
    overrides = { "scenario:static.level_m" = 0.02 }   # fixed for every case of the group
    param = "scenario:static.level_m"    # optional sweep: one case per value ...
    values = [0.0, 0.01, 0.02]
    label = "fill level [m]"             # axis label of the sweep figure
    # ... or explicit cases (mutually exclusive with param/values):
    [[group.case]]
    label = "oil"
    scenario = "pour-oil-v1"             # optional: another scenario for this case
    overrides = { "synth:snr_db" = 20 }

Override keys are ``TARGET:KEY``; TARGET is one of :data:`OVERRIDE_TARGETS` (``scenario`` -> the
``overrides`` of ``sim.scenario.load_scenario``, ``synth`` -> keyword arguments of the synthesizer,
``pipeline`` -> keyword arguments of the pipeline, ``tracker`` -> keyword arguments of every tracker,
``stage`` / ``driver`` -> keyword arguments of the measurement stage / of the
:class:`radareye.measure.driver.MeasuredTracker` behind it (trackers that have one),
``geometry`` -> fields of the :class:`radareye.dsp.types.MountGeometry` given to the pipeline, ``trial`` ->
``duration_s`` / ``n_frames`` / ``interferer_gain_db``: the amplitude of every interfering echo (labels in
``benchmarks.runner.INTERFERER_LABELS``: gripper, source container, stream, double bounces) scaled by this
gain before ADC synthesis, the surface, bottom, rim and table untouched). A bad file raises
:class:`SuiteError` naming the file and the key.
"""

from __future__ import annotations

import hashlib
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from radareye.errors import RadarEyeError

SUITES_DIR = Path(__file__).resolve().parent / "suites"
ROLES = ("static-fill", "pour", "sweep")
OVERRIDE_TARGETS = ("scenario", "synth", "pipeline", "tracker", "stage", "driver", "geometry", "trial")
TRIAL_KEYS = ("duration_s", "n_frames", "interferer_gain_db")
_NAME_RE = re.compile(r"^[a-z0-9][a-z0-9_-]*$")
_SUITE_KEYS = {
    "name",
    "description",
    "synth",
    "trackers",
    "seeds",
    "base_seed",
    "lock_threshold_cm",
    "extra_metrics",
    "group",
    "kind",
}
_GROUP_KEYS = {
    "name",
    "role",
    "scenario",
    "duration_s",
    "n_frames",
    "seeds",
    "save_spectra",
    "overrides",
    "param",
    "values",
    "label",
    "case",
    "description",
}
_CASE_KEYS = {"label", "scenario", "overrides", "value"}

Scalar = bool | int | float | str


class SuiteError(RadarEyeError):
    """A suite file that cannot be used: names the file and the key (``group[1].values``)."""

    def __init__(self, path: str, key: str, reason: str) -> None:
        self.path = path
        self.key = key
        self.reason = reason
        super().__init__(f"{path}: {key}: {reason}" if key else f"{path}: {reason}")


@dataclass(frozen=True)
class Case:
    """One point of a group: ``label`` (figure tick / CSV column), ``value`` (the swept number when numeric,
    else the label), the scenario id and the overrides ``((TARGET:KEY, value), ...)`` sorted by key."""

    label: str
    value: Scalar
    scenario: str
    overrides: tuple[tuple[str, Scalar], ...]


@dataclass(frozen=True)
class Group:
    """A ``[[group]]`` of a suite (see the module docstring for the fields)."""

    name: str
    role: str
    scenario: str
    cases: tuple[Case, ...]
    seeds: int | None = None
    duration_s: float | None = None
    n_frames: int | None = None
    save_spectra: bool = False
    param: str | None = None
    label: str = ""
    description: str = ""


@dataclass(frozen=True)
class TrialSpec:
    """One independent trial: everything a worker needs, picklable, no open resources.

    ``index`` is the trial's position in the suite (results are ordered by it whatever the executor);
    ``seed`` seeds both the scene and the synthesizer's noise; ``overrides`` as in :class:`Case`.
    """

    index: int
    trial_id: str
    suite: str
    group: str
    role: str
    case_label: str
    case_value: Scalar
    scenario: str
    overrides: tuple[tuple[str, Scalar], ...]
    seed: int
    synth: str
    trackers: tuple[str, ...]
    duration_s: float | None = None
    n_frames: int | None = None
    save_spectra: bool = False
    lock_threshold_cm: float = 2.0
    extra_metrics: tuple[str, ...] = ()

    def overrides_for(self, target: str) -> dict[str, Scalar]:
        """The overrides of one target (``scenario``, ``synth``, ...) as ``{KEY: value}``."""
        prefix = target + ":"
        return {k[len(prefix) :]: v for k, v in self.overrides if k.startswith(prefix)}


@dataclass(frozen=True)
class Suite:
    """A parsed suite file. ``sha256`` is the hash of the file's bytes (recorded in results' provenance)."""

    name: str
    path: str
    sha256: str
    text: str
    description: str
    kind: str
    synth: str
    trackers: tuple[str, ...]
    seeds: int
    base_seed: int
    lock_threshold_cm: float
    extra_metrics: tuple[str, ...]
    groups: tuple[Group, ...] = field(default=())

    def trials(
        self,
        *,
        seeds: int | None = None,
        trackers: Sequence[str] | None = None,
        synth: str | None = None,
    ) -> list[TrialSpec]:
        """Expand the suite into trials: every group x case x seed, in file order.

        ``seeds`` (if given) replaces every group's number of seeds; ``trackers`` and ``synth`` replace the
        suite defaults.
        """
        if seeds is not None and seeds < 1:
            raise SuiteError(self.path, "seeds", f"must be >= 1, got {seeds}")
        trk = tuple(trackers) if trackers is not None else self.trackers
        syn = synth or self.synth
        out: list[TrialSpec] = []
        for g in self.groups:
            n_seeds = seeds if seeds is not None else (g.seeds or self.seeds)
            for ci, case in enumerate(g.cases):
                trial_over = {k.split(":", 1)[1]: v for k, v in case.overrides if k.startswith("trial:")}
                duration = trial_over.get("duration_s", g.duration_s)
                n_frames = trial_over.get("n_frames", g.n_frames)
                for s in range(n_seeds):
                    seed = self.base_seed + s
                    tid = f"{g.name}-c{ci:02d}-s{seed}"
                    out.append(
                        TrialSpec(
                            index=len(out),
                            trial_id=tid,
                            suite=self.name,
                            group=g.name,
                            role=g.role,
                            case_label=case.label,
                            case_value=case.value,
                            scenario=case.scenario,
                            overrides=case.overrides,
                            seed=seed,
                            synth=syn,
                            trackers=trk,
                            duration_s=None if duration is None else float(duration),
                            n_frames=None if n_frames is None else int(n_frames),
                            save_spectra=g.save_spectra,
                            lock_threshold_cm=self.lock_threshold_cm,
                            extra_metrics=self.extra_metrics,
                        )
                    )
        return out


def available_suites() -> list[str]:
    """Names of the suite files shipped in ``benchmarks/suites`` (plus ``latency``, which is code)."""
    return sorted({p.stem for p in SUITES_DIR.glob("*.toml")} | {"latency"})


def suite_path(name_or_path: str | Path) -> Path:
    """The file of a suite given by name (``quick``) or by path (``my/suite.toml``)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise SuiteError(str(p), "", "suite file not found")
        return p
    candidate = SUITES_DIR / f"{name_or_path}.toml"
    if not candidate.exists():
        raise SuiteError(
            str(candidate), "", f"unknown suite {str(name_or_path)!r}; known: {', '.join(available_suites())}"
        )
    return candidate


def load_suite(name_or_path: str | Path) -> Suite:
    """Parse and validate a suite file (by name or path). Raises :class:`SuiteError` naming file and key."""
    path = suite_path(name_or_path)
    raw = path.read_bytes()
    return parse_suite(raw.decode("utf-8"), str(path), expected_name=path.stem)


def parse_suite(text: str, path: str = "<string>", expected_name: str | None = None) -> Suite:
    """Parse suite TOML text (see the module docstring). ``path`` is used in error messages only."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SuiteError(path, "", f"not valid TOML: {exc}") from None
    _unknown_keys(data, _SUITE_KEYS, path, "")
    name = _get(data, "name", str, path, "")
    if not _NAME_RE.match(name):
        raise SuiteError(path, "name", f"must match {_NAME_RE.pattern}, got {name!r}")
    if expected_name is not None and name != expected_name:
        raise SuiteError(path, "name", f"{name!r} does not match the file name {expected_name!r}")
    kind = _get(data, "kind", str, path, "", default="trials")
    if kind not in ("trials",):
        raise SuiteError(path, "kind", f"must be 'trials', got {kind!r}")
    synth = _get(data, "synth", str, path, "", default="analytic")
    trackers = tuple(_get_list(data, "trackers", str, path, "", default=["physics", "peak", "smooth", "kalman"]))
    if not trackers:
        raise SuiteError(path, "trackers", "must name at least one tracker")
    seeds = _get(data, "seeds", int, path, "", default=1)
    if seeds < 1:
        raise SuiteError(path, "seeds", f"must be >= 1, got {seeds}")
    base_seed = _get(data, "base_seed", int, path, "", default=0)
    lock = float(_get(data, "lock_threshold_cm", (int, float), path, "", default=2.0))
    if not lock > 0:
        raise SuiteError(path, "lock_threshold_cm", f"must be > 0, got {lock}")
    extra = tuple(_get_list(data, "extra_metrics", str, path, "", default=[]))
    groups_raw = data.get("group")
    if not isinstance(groups_raw, list) or not groups_raw:
        raise SuiteError(path, "group", "a suite needs at least one [[group]] table")
    groups: list[Group] = []
    seen: set[str] = set()
    for gi, g in enumerate(groups_raw):
        grp = _parse_group(g, path, f"group[{gi}]")
        if grp.name in seen:
            raise SuiteError(path, f"group[{gi}].name", f"duplicate group name {grp.name!r}")
        seen.add(grp.name)
        groups.append(grp)
    return Suite(
        name=name,
        path=path,
        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
        text=text,
        description=_get(data, "description", str, path, "", default=""),
        kind=kind,
        synth=synth,
        trackers=trackers,
        seeds=seeds,
        base_seed=base_seed,
        lock_threshold_cm=lock,
        extra_metrics=extra,
        groups=tuple(groups),
    )


def _parse_group(g: Any, path: str, key: str) -> Group:
    if not isinstance(g, dict):
        raise SuiteError(path, key, "must be a table")
    _unknown_keys(g, _GROUP_KEYS, path, key)
    name = _get(g, "name", str, path, key)
    if not _NAME_RE.match(name):
        raise SuiteError(path, f"{key}.name", f"must match {_NAME_RE.pattern}, got {name!r}")
    role = _get(g, "role", str, path, key)
    if role not in ROLES:
        raise SuiteError(path, f"{key}.role", f"must be one of {', '.join(ROLES)}, got {role!r}")
    scenario = _get(g, "scenario", str, path, key)
    fixed = _parse_overrides(g.get("overrides", {}), path, f"{key}.overrides")
    param = _get(g, "param", str, path, key, default=None)
    has_values = "values" in g
    has_cases = "case" in g
    if has_cases and (param is not None or has_values):
        raise SuiteError(path, f"{key}.case", "use either param/values or [[group.case]] tables, not both")
    if (param is None) != (not has_values):
        raise SuiteError(path, f"{key}.param" if param is None else f"{key}.values", "param and values go together")
    cases: list[Case] = []
    if param is not None:
        _check_override_key(param, path, f"{key}.param")
        values = g["values"]
        if not isinstance(values, list) or not values:
            raise SuiteError(path, f"{key}.values", "must be a non-empty list")
        for vi, v in enumerate(values):
            if not isinstance(v, bool | int | float | str):
                raise SuiteError(path, f"{key}.values[{vi}]", f"must be a number or a string, got {type(v).__name__}")
            over = dict(fixed)
            over[param] = v
            cases.append(Case(_fmt_value(v), v, scenario, tuple(sorted(over.items()))))
    elif has_cases:
        raw_cases = g["case"]
        if not isinstance(raw_cases, list) or not raw_cases:
            raise SuiteError(path, f"{key}.case", "must be a non-empty array of tables")
        for ci, c in enumerate(raw_cases):
            ck = f"{key}.case[{ci}]"
            if not isinstance(c, dict):
                raise SuiteError(path, ck, "must be a table")
            _unknown_keys(c, _CASE_KEYS, path, ck)
            label = _get(c, "label", str, path, ck)
            over = dict(fixed)
            over.update(_parse_overrides(c.get("overrides", {}), path, f"{ck}.overrides"))
            value = c.get("value", label)
            if not isinstance(value, bool | int | float | str):
                raise SuiteError(path, f"{ck}.value", "must be a number or a string")
            cases.append(
                Case(label, value, _get(c, "scenario", str, path, ck, default=scenario), tuple(sorted(over.items())))
            )
    else:
        cases.append(Case(name, name, scenario, tuple(sorted(fixed.items()))))
    labels = [c.label for c in cases]
    if len(set(labels)) != len(labels):
        raise SuiteError(path, key, f"case labels must be unique, got {labels}")
    seeds = _get(g, "seeds", int, path, key, default=None)
    if seeds is not None and seeds < 1:
        raise SuiteError(path, f"{key}.seeds", f"must be >= 1, got {seeds}")
    duration = _get(g, "duration_s", (int, float), path, key, default=None)
    if duration is not None and not duration > 0:
        raise SuiteError(path, f"{key}.duration_s", f"must be > 0, got {duration}")
    n_frames = _get(g, "n_frames", int, path, key, default=None)
    if n_frames is not None and n_frames < 1:
        raise SuiteError(path, f"{key}.n_frames", f"must be >= 1, got {n_frames}")
    return Group(
        name=name,
        role=role,
        scenario=scenario,
        cases=tuple(cases),
        seeds=seeds,
        duration_s=float(duration) if duration is not None else None,
        n_frames=n_frames,
        save_spectra=bool(_get(g, "save_spectra", bool, path, key, default=False)),
        param=param,
        label=_get(g, "label", str, path, key, default=param or ""),
        description=_get(g, "description", str, path, key, default=""),
    )


def _parse_overrides(raw: Any, path: str, key: str) -> dict[str, Scalar]:
    if not isinstance(raw, dict):
        raise SuiteError(path, key, "must be a table of 'TARGET:KEY' = value")
    out: dict[str, Scalar] = {}
    for k, v in raw.items():
        _check_override_key(k, path, f"{key}.{k}")
        if not isinstance(v, bool | int | float | str):
            raise SuiteError(path, f"{key}.{k}", f"must be a number, boolean or string, got {type(v).__name__}")
        out[k] = v
    return out


def _check_override_key(k: str, path: str, key: str) -> None:
    target, sep, rest = k.partition(":")
    if not sep or not rest:
        raise SuiteError(path, key, f"override keys are 'TARGET:KEY' with TARGET in {', '.join(OVERRIDE_TARGETS)}")
    if target not in OVERRIDE_TARGETS:
        raise SuiteError(path, key, f"unknown override target {target!r}; known: {', '.join(OVERRIDE_TARGETS)}")
    if target == "trial" and rest not in TRIAL_KEYS:
        raise SuiteError(path, key, f"trial overrides are {', '.join(TRIAL_KEYS)}, got {rest!r}")


def _fmt_value(v: Scalar) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _unknown_keys(d: dict, allowed: set[str], path: str, key: str) -> None:
    for k in d:
        if k not in allowed:
            where = f"{key}.{k}" if key else k
            raise SuiteError(path, where, f"unknown key; allowed: {', '.join(sorted(allowed))}")


_MISSING = object()


def _get(d: dict, k: str, typ: type | tuple[type, ...], path: str, key: str, default: Any = _MISSING) -> Any:
    where = f"{key}.{k}" if key else k
    if k not in d:
        if default is _MISSING:
            raise SuiteError(path, where, "missing")
        return default
    v = d[k]
    types = typ if isinstance(typ, tuple) else (typ,)
    if (isinstance(v, bool) and bool not in types) or not isinstance(v, types):
        names = "/".join(t.__name__ for t in types)
        raise SuiteError(path, where, f"must be {names}, got {type(v).__name__} {v!r}")
    return v


def _get_list(d: dict, k: str, typ: type, path: str, key: str, default: Any = _MISSING) -> list:
    where = f"{key}.{k}" if key else k
    v = d.get(k, _MISSING)
    if v is _MISSING:
        if default is _MISSING:
            raise SuiteError(path, where, "missing")
        return list(default)
    if not isinstance(v, list) or not all(isinstance(x, typ) for x in v):
        raise SuiteError(path, where, f"must be a list of {typ.__name__}")
    return v


def with_trackers(spec: TrialSpec, trackers: Sequence[str]) -> TrialSpec:
    """A copy of ``spec`` running other trackers."""
    return replace(spec, trackers=tuple(trackers))
