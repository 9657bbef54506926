"""Campaign files: ``parse_campaign`` / ``load_campaign`` check a campaign's TOML (the format is in the
package docstring, ``testbed.experiment.campaign``) and expand its grids into ``RunConfig`` runs.

Every key is checked and every error is one ``ConfigError`` line naming the file and the key.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from testbed.errors import did_you_mean
from testbed.experiment.campaign.sweeps import Axis, axis_runs, custom_loadings, grid_axes, monte_carlo_runs
from testbed.experiment.config import (
    AUTO_DURATION,
    MANOEUVRES,
    SENSOR_PROFILES,
    ConfigError,
    RunConfig,
    auto_duration_s,
)
from testbed.vehicle.params import ALL_LOADINGS, LOADINGS

__all__ = ["AUTO_DURATION", "Campaign", "auto_duration_s", "auto_run_timeout_s", "load_campaign", "parse_campaign"]

_CAMPAIGN_KEYS = ("name", "description")
_AXIS_KEYS = ("manoeuvre_params", "sensor_params", "vehicle_params", "estimator_options")
_GRID_KEYS = ("manoeuvres", "loadings", "speeds_kmh", "sensors", "seeds", "controllers", *_AXIS_KEYS)
_GRID_REQUIRED = ("manoeuvres", "loadings", "speeds_kmh")
_GRID_FIELD = {
    "manoeuvre": "manoeuvres",
    "loading": "loadings",
    "speed_kmh": "speeds_kmh",
    "sensors": "sensors",
    "seed": "seeds",
    "controller": "controllers",
}
_RUN_KEYS = (*(f for f in RunConfig.__dataclass_fields__ if f not in _GRID_FIELD), "run_timeout_s")

TIMEOUT_BASE_S = 60.0
"""``run_timeout_s = "auto"``: the fixed part of a run's time limit (s): the run's set-up (the PyBullet
client and the model), its log and CSV, on a loaded host (the worker's imports are not charged)."""
TIMEOUT_PER_STEP_S = 0.01
"""``run_timeout_s = "auto"``: the part per physics step (settling and recorded), 10 ms. A step costs
~0.2 ms (measured: the paper's lane change at 80 km/h, 17,000 steps, 3.2 s), so the limit (230 s there) is
~70 times a run's expected time: a run that exceeds it is stuck (a plug-in that sleeps or loops), not slow."""


def auto_run_timeout_s(config: RunConfig) -> float:
    """The time limit of ``run_timeout_s = "auto"`` for one run (s): ``TIMEOUT_BASE_S`` plus
    ``TIMEOUT_PER_STEP_S`` per physics step, e.g. 290 s for a 15 s run after 8 s of settling at 1 ms."""
    return TIMEOUT_BASE_S + TIMEOUT_PER_STEP_S * (config.n_settle_steps + config.n_steps)


GridPoint = tuple[str, str, float, str, int]
"""One run of a grid: (manoeuvre, loading, speed_kmh, sensors, seed)."""


@dataclass(frozen=True)
class Campaign:
    """A validated campaign: its runs in order, and the text it was read from."""

    name: str
    description: str
    runs: tuple[RunConfig, ...]
    source: str = "<string>"  # file path, for messages
    source_text: str = ""
    source_sha256: str = ""
    run_timeout_s: float | None = None  # seconds; None: "auto" (``auto_run_timeout_s``)

    def __post_init__(self) -> None:
        first: dict[str, RunConfig] = {}
        for r in self.runs:
            if r.run_id in first:
                raise ConfigError(f"{self.source}: {_collision(r.run_id, first[r.run_id], r)}")
            first[r.run_id] = r
        if not self.runs:
            raise ConfigError(f"{self.source}: the campaign has no runs")

    @property
    def run_ids(self) -> tuple[str, ...]:
        return tuple(r.run_id for r in self.runs)

    def time_limit_s(self, config: RunConfig) -> float:
        """The wall-time limit of one run (``[run] run_timeout_s``, or the "auto" formula)."""
        return self.run_timeout_s if self.run_timeout_s is not None else auto_run_timeout_s(config)


def _collision(run_id: str, a: RunConfig, b: RunConfig, where_a: str = "", where_b: str = "") -> str:
    """The problem of two runs of one id: a repeat, or two configurations the id does not tell apart."""
    diff = a.differences(b)
    if not diff:
        return f"run {run_id!r} repeats a run" + (f" of {where_a}" if where_a else "")
    places = f" ({where_a} and {where_b})" if where_a else ""
    return (
        f"run id {run_id!r} names two different configurations{places}, which differ in {diff}; "
        "a campaign's run ids must tell its runs apart"
    )


def _err(source: str, key: str, problem: str) -> ConfigError:
    return ConfigError(f"{source}: {key}: {problem}" if key else f"{source}: {problem}")


def _check_keys(source: str, table: Any, where: str, known: Sequence[str]) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise _err(source, where, f"must be a table, got {type(table).__name__}")
    for k in table:
        if k not in known:
            raise _err(
                source,
                f"{where}.{k}" if where else k,
                f"unknown key (known in {where or 'the file'}: {', '.join(known)})",
            )
    return table


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _list(source: str, key: str, value: Any, kind: str, ok: Callable[[Any], bool]) -> list[Any]:
    if not isinstance(value, list):
        raise _err(source, key, f"must be a list of {kind}, got {value!r}")
    if not value:
        raise _err(source, key, "must not be empty")
    for i, v in enumerate(value):
        if not ok(v):
            raise _err(source, f"{key}[{i}]", f"must be {kind[:-1] if kind.endswith('s') else kind}, got {v!r}")
    seen = set()
    for i, v in enumerate(value):
        if v in seen:
            raise _err(source, f"{key}[{i}]", f"repeats {v!r}")
        seen.add(v)
    return list(value)


def _names(
    source: str,
    key: str,
    value: Any,
    known: Sequence[str],
    what: str,
    *,
    allow_all: bool,
    all_means: Sequence[str] | None = None,
) -> list[str]:
    if allow_all and value == "all":
        return list(known if all_means is None else all_means)
    names = _list(source, key, value, "names", lambda v: isinstance(v, str) and bool(v))
    for i, v in enumerate(names):
        if v not in known:
            raise _err(source, f"{key}[{i}]", f"unknown {what} {v!r} (known: {', '.join(known)})")
    return names


def _grid(source: str, where: str, g: Any, custom: Sequence[str] = ()) -> list[GridPoint]:
    g = _check_keys(source, g, where, _GRID_KEYS)
    for k in _GRID_REQUIRED:
        if k not in g:
            raise _err(source, f"{where}.{k}", "missing (required)")
    man = _names(source, f"{where}.manoeuvres", g["manoeuvres"], MANOEUVRES, "manoeuvre", allow_all=True)
    # "all" is the paper's Table 1; the tuning loadings are accepted by name only.
    loads = _names(
        source,
        f"{where}.loadings",
        g["loadings"],
        (*ALL_LOADINGS, *custom),
        "loading",
        allow_all=True,
        all_means=tuple(LOADINGS),
    )
    speeds = _list(source, f"{where}.speeds_kmh", g["speeds_kmh"], "numbers (km/h)", _is_number)
    for i, v in enumerate(speeds):
        if v <= 0:
            raise _err(source, f"{where}.speeds_kmh[{i}]", f"must be a positive speed in km/h, got {v!r}")
    sensors = _names(
        source, f"{where}.sensors", g.get("sensors", ["ideal"]), SENSOR_PROFILES, "sensor profile", allow_all=True
    )
    seeds = _list(
        source,
        f"{where}.seeds",
        g.get("seeds", [0]),
        "non-negative integers",
        lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
    )
    return list(itertools.product(man, loads, [float(s) for s in speeds], sensors, seeds))


def _run_table(source: str, r: Any) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    r = _check_keys(source, r, "run", _RUN_KEYS)
    common = {k: v for k, v in r.items() if k not in ("manoeuvre_params", "run_timeout_s")}
    for k in (
        "sensor_params",
        "vehicle_params",
        "estimator_options",
        "controller_options",
    ):  # tables (RunConfig checks)
        if k in common and not isinstance(common[k], dict):
            raise _err(source, f"run.{k}", f"must be a table, got {common[k]!r}")
    for k in ("loading_params", "tag"):  # set by [[loading]] and by the grid's axes
        if k in common:
            raise _err(source, f"run.{k}", "is set by the campaign ([[loading]] tables, the grid's axes), not in [run]")
    if "estimators" in common:
        common["estimators"] = tuple(
            _list(source, "run.estimators", common["estimators"], "names", lambda v: isinstance(v, str) and bool(v))
        )
    for k, v in common.items():
        if k == "duration_s" and v == AUTO_DURATION:
            continue
        if k not in (
            "estimators",
            "sensor_params",
            "vehicle_params",
            "estimator_options",
            "controller_options",
        ) and not (_is_number(v)):
            what = 'a number or "auto"' if k == "duration_s" else "a number"
            raise _err(source, f"run.{k}", f"must be {what}, got {v!r}")
    per_man: dict[str, dict[str, Any]] = {}
    mp = r.get("manoeuvre_params", {})
    mp = _check_keys(source, mp, "run.manoeuvre_params", MANOEUVRES)
    for man, table in mp.items():
        where = f"run.manoeuvre_params.{man}"
        if not isinstance(table, dict):
            raise _err(source, where, f"must be a table of numbers, got {table!r}")
        known = _manoeuvre_parameters(man)
        for k, v in table.items():
            if known is not None and k not in known:
                raise _err(source, f"{where}.{k}", f"unknown parameter of {man!r} (known: {', '.join(sorted(known))})")
            if not _is_number(v):
                raise _err(source, f"{where}.{k}", f"must be a number, got {v!r}")
        per_man[man] = dict(table)
    return common, per_man


def _run_timeout(source: str, r: Any) -> float | None:
    """``[run] run_timeout_s``: a positive number of seconds, or "auto" (the default: None)."""
    v: Any = r.get("run_timeout_s", AUTO_DURATION) if isinstance(r, dict) else AUTO_DURATION
    if v == AUTO_DURATION:
        return None
    if not _is_number(v) or v <= 0:
        raise _err(source, "run.run_timeout_s", f'must be a positive number of seconds or "auto", got {v!r}')
    return float(v)


def _manoeuvre_parameters(name: str) -> tuple[str, ...] | None:
    """The free parameters of a manoeuvre from its registry (``testbed.scenario.manoeuvres``), or ``None`` if
    the registry cannot be imported here (the runs then check them)."""
    try:
        from testbed.scenario.manoeuvres import MANOEUVRES as REGISTRY
    except ImportError:
        return None
    spec = REGISTRY.get(name)
    return tuple(spec.defaults) if spec is not None else None


def _config_error_key(msg: str, grid_where: str, manoeuvre: str) -> str:
    """The campaign key behind a ``RunConfig`` error (its messages start with the field name)."""
    head = msg.split(" ", 1)[0]
    if head.startswith("manoeuvre_params."):
        return f"run.manoeuvre_params.{manoeuvre}.{head.split('.', 1)[1]}"
    if head.rstrip(":").startswith(("sensor_params", "vehicle_params", "estimator_options")):
        return f"run.{head.rstrip(':')}"
    if head.rstrip(":").startswith("loading_params"):
        return "loading"
    if head in _GRID_FIELD:
        return f"{grid_where}.{_GRID_FIELD[head]}"
    if head in RunConfig.__dataclass_fields__:
        return f"run.{head}"
    return "run"


def _check_estimators(source: str, names: Iterable[str], runs: Sequence[RunConfig] = ()) -> None:
    from estimators import EstimatorError, resolve_estimator
    from estimators.registry import estimator_options

    for i, name in enumerate(names):
        try:
            resolve_estimator(name)
        except EstimatorError as exc:
            raise _err(source, f"run.estimators[{i}]", str(exc)) from None
        except ImportError:
            # The built-in registry itself is not importable (a partial checkout): the runs will
            # report it; a campaign file is not wrong because of it.
            return
    seen: set[tuple[str, str]] = set()
    for r in runs:  # every distinct set of estimator options: names and dataclass fields exist
        for name, opts in r.estimator_options.items():
            key = (name, repr(sorted(opts.items())))
            if key in seen:
                continue
            seen.add(key)
            try:
                estimator_options(name, resolve_estimator(name), opts)
            except EstimatorError as exc:
                raise _err(source, f"estimator_options.{name}", f"{exc} (run {r.run_id!r})") from None


def _controllers(source: str, where: str, g: Any, common: Mapping[str, Any]) -> list[str]:
    """A grid's ``controllers`` axis (default ``["none"]``, the open loop), and ``[run] controller_options``
    (controller -> its options) checked to name only controllers of some grid's axis is left to RunConfig."""
    if not isinstance(g, dict):
        return ["none"]
    names = _list(
        source, f"{where}.controllers", g.get("controllers", ["none"]), "controller names", lambda v: isinstance(v, str)
    )
    if len(set(names)) != len(names):
        raise _err(source, f"{where}.controllers", f"must not repeat a controller, got {names!r}")
    opts = common.get("controller_options", {})
    for name, table in dict(opts).items():
        if not isinstance(table, dict):
            raise _err(source, f"run.controller_options.{name}", f"must be a table of options, got {table!r}")
    return [str(n) for n in names]


def _grid_tables(source: str, grids: Any) -> list[tuple[str, Any]]:
    """(key, table) of each grid: one ``[grid]`` table or an array of ``[[grid]]`` tables."""
    if isinstance(grids, dict):
        return [("grid", grids)]
    if isinstance(grids, list) and grids:
        return [(f"grid[{i}]", g) for i, g in enumerate(grids)]
    raise _err(source, "grid", "must be a table [grid] or a non-empty array of tables [[grid]]")


def _grid_runs(
    source: str,
    grids: list[tuple[str, Any]],
    common: Mapping[str, Any],
    per_man: Mapping[str, dict[str, Any]],
    custom: Mapping[str, Mapping[str, float]] | None = None,
) -> list[RunConfig]:
    """The runs of every grid, in file order (each grid point times its axes, ``sweeps.axis_runs``); a run
    id may not appear twice. ``custom``: the ``[[loading]]`` tables, name -> ``loading_params``."""
    custom = custom or {}
    runs: list[RunConfig] = []
    where_of: dict[str, tuple[str, RunConfig]] = {}
    for where, g in grids:
        axes: list[Axis] = grid_axes(source, where, g) if isinstance(g, dict) else []
        controllers = _controllers(source, where, g, common)
        for (man, load, speed, sens, seed), ctrl in itertools.product(
            _grid(source, where, g, tuple(custom)), controllers
        ):
            for extra in axis_runs(axes, man, common, per_man.get(man, {})):
                try:
                    kw = dict(common)
                    kw.update(extra)
                    kw["controller"] = ctrl
                    kw["controller_options"] = dict(common.get("controller_options", {})).get(ctrl, {})
                    if kw.get("duration_s") == AUTO_DURATION:
                        kw["duration_s"] = auto_duration_s(man, speed, kw.get("manoeuvre_params", {}))
                    kw.setdefault("manoeuvre_params", per_man.get(man, {}))
                    cfg = RunConfig(
                        manoeuvre=man,
                        loading=load,
                        speed_kmh=speed,
                        sensors=sens,
                        seed=seed,
                        loading_params=custom.get(load, {}),
                        **kw,
                    )
                except ConfigError as exc:
                    raise _err(source, _config_error_key(str(exc), where, man), str(exc)) from None
                if cfg.run_id in where_of:
                    w, other = where_of[cfg.run_id]
                    raise _err(source, where, _collision(cfg.run_id, other, cfg, w, where))
                where_of[cfg.run_id] = (where, cfg)
                runs.append(cfg)
    return runs


def parse_campaign(text: str, source: str = "<string>", *, check_estimators: bool = True) -> Campaign:
    """Validate campaign TOML ``text`` (see the package docstring); ``source`` names it in errors."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _err(source, "", f"malformed TOML: {str(exc).splitlines()[0]}") from None
    _check_keys(source, doc, "", ("campaign", "grid", "run", "loading", "monte_carlo"))
    if "campaign" not in doc:
        raise _err(source, "campaign", "missing (required)")
    if "grid" not in doc and "monte_carlo" not in doc:
        raise _err(source, "grid", "missing (required: a [grid], [[grid]] tables or a [monte_carlo] section)")
    c = _check_keys(source, doc["campaign"], "campaign", _CAMPAIGN_KEYS)
    name = c.get("name")
    if not isinstance(name, str) or not name.strip():
        raise _err(source, "campaign.name", f"must be a non-empty string, got {name!r}")
    desc = c.get("description", "")
    if not isinstance(desc, str):
        raise _err(source, "campaign.description", f"must be a string, got {desc!r}")
    custom = custom_loadings(source, doc.get("loading", []))
    common, per_man = _run_table(source, doc.get("run", {}))
    run_timeout_s = _run_timeout(source, doc.get("run", {}))
    runs = _grid_runs(source, _grid_tables(source, doc["grid"]), common, per_man, custom) if "grid" in doc else []
    if "monte_carlo" in doc:
        mc = monte_carlo_runs(source, doc["monte_carlo"], common, per_man, custom)
        by_id = {r.run_id: r for r in runs}
        for r in mc:
            if r.run_id in by_id:
                raise _err(source, "monte_carlo", _collision(r.run_id, by_id[r.run_id], r, "grid", "monte_carlo"))
            by_id[r.run_id] = r
        runs += mc
    if not runs:
        raise _err(source, "", "the campaign has no runs")
    if check_estimators:
        _check_estimators(source, runs[0].estimators, runs)
    return Campaign(
        name=name.strip(),
        description=desc.strip(),
        runs=tuple(runs),
        source=source,
        source_text=text,
        source_sha256=hashlib.sha256(text.encode()).hexdigest(),
        run_timeout_s=run_timeout_s,
    )


def load_campaign(path: str | os.PathLike[str], *, check_estimators: bool = True) -> Campaign:
    """Read and validate a campaign file; any problem raises ``ConfigError`` with one line naming the
    file and the key."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        near = {str(q): q for q in p.parent.glob("*.toml")} if p.parent.is_dir() else {}
        hint = did_you_mean(str(p), near)
        raise ConfigError(f"{p}: campaign file not found{hint}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read the campaign file ({exc})") from None
    return parse_campaign(text, str(p), check_estimators=check_estimators)
