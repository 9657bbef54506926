"""Closed-loop campaign scores (``docs/closed_loop.md``, "Scores"): each closed-loop run against its open-loop twin.

The twin of a run is the same configuration with the controller ``none`` (``twin_run_id``); a campaign with a
``controllers`` axis that includes ``none`` holds both. Per closed-loop run (``closed_loop_table``):

- ``rolled_over`` and the twin's ``open_rolled_over``; ``prevented``: the twin rolled over, this run did not;
- ``first_intervention_s``: the controller's first brake demand or engine cut (recorded time);
  ``lead_s``: the twin's first trailer-wheel lift minus it (> 0: the controller acted before the lift);
- ``speed_lost_kmh``: the run's speed at t = 0 minus its speed at its end (the open-loop speed controller holds
  its speed to within ~1 km/h, so this is the speed the intervention cost);
- ``path_dev_beyond_open_m``: the run's largest |path error| minus the twin's;
- ``nuisance``: the controller intervened although its twin never lifted a wheel of any unit.

``closed_loop_scores`` sums them per controller and sensor profile: the rollovers prevented out of the
open-loop rollovers, the nuisance interventions out of the twins without a wheel lift, the speed lost.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import pandas as pd

from testbed.records.config import OPEN_LOOP

__all__ = [
    "CLOSED_LOOP_CSV",
    "SCORE_COLUMNS",
    "closed_loop_scores",
    "closed_loop_table",
    "twin_run_id",
    "write_closed_loop_csv",
]

CLOSED_LOOP_CSV = "closed_loop.csv"

SCORE_COLUMNS = (
    ("controller", "controller"),
    ("sensors", "sensors"),
    ("runs", "runs"),
    ("prevented_text", "rollovers prevented / open-loop rollovers"),
    ("rolled", "closed-loop rollovers"),
    ("nuisance_text", "nuisance interventions / runs without a lift"),
    ("intervened", "runs with an intervention"),
    ("lead_median_s", "median lead before the open-loop lift (s)"),
    ("speed_lost_mean_kmh", "mean speed lost when intervening (km/h)"),
    ("path_dev_mean_m", "mean path deviation beyond open loop (m)"),
)


def _controller(cfg: Any) -> str:
    return str(getattr(cfg, "controller", OPEN_LOOP) or OPEN_LOOP)


def twin_run_id(cfg: Any) -> str:
    """The run id of ``cfg`` with the controller ``none`` (its open-loop twin)."""
    return dataclasses.replace(cfg, controller=OPEN_LOOP, controller_options={}).run_id


def _lift_any(summary: Mapping[str, Any]) -> bool:
    return any(v is not None for v in dict(summary.get("wheel_lift_time_s") or {}).values())


def _f(x: Any) -> float:
    return float(x) if isinstance(x, (int, float)) and x is not None and math.isfinite(float(x)) else math.nan


def _configs(summaries: Mapping[str, Mapping[str, Any]]) -> list[Any]:
    from testbed.experiment.config import RunConfig

    out = []
    for s in summaries.values():
        try:
            out.append(RunConfig.from_dict(s["config"]))
        except Exception:  # a summary without a readable configuration has no twin to be scored against
            continue
    return out


def closed_loop_table(summaries: Mapping[str, Mapping[str, Any]], runs: Iterable[Any] | None = None) -> pd.DataFrame:
    """One row per closed-loop run whose summary and twin's summary are there (module docstring); ``runs``:
    the configurations (default: from each summary's ``config``)."""
    rows = []
    for cfg in runs if runs is not None else _configs(summaries):
        ctrl = _controller(cfg)
        if ctrl == OPEN_LOOP or cfg.run_id not in summaries:
            continue
        twin = summaries.get(twin_run_id(cfg))
        if twin is None:
            continue
        s = summaries[cfg.run_id]
        cl = dict(s.get("closed_loop") or {})
        first = _f(cl.get("first_intervention_s"))
        lift = _f(dict(twin.get("wheel_lift_time_s") or {}).get("trailer"))
        v_end = _f(cl.get("speed_end_mps"))
        rows.append(
            {
                "run_id": cfg.run_id,
                "twin_run_id": twin_run_id(cfg),
                "controller": ctrl,
                "manoeuvre": cfg.manoeuvre,
                "loading": cfg.loading,
                "speed_kmh": float(cfg.speed_kmh),
                "sensors": cfg.sensors,
                "seed": cfg.seed,
                "open_rolled_over": bool(twin.get("rolled_over", False)),
                "rolled_over": bool(s.get("rolled_over", False)),
                "open_lift": _lift_any(twin),
                "open_trailer_lift_s": lift,
                "first_intervention_s": first,
                "lead_s": lift - first if math.isfinite(lift) and math.isfinite(first) else math.nan,
                "intervened": math.isfinite(first),
                "speed_lost_kmh": float(cfg.speed_kmh) - 3.6 * v_end if math.isfinite(v_end) else math.nan,
                "path_dev_beyond_open_m": _f(s.get("max_abs_path_error_m")) - _f(twin.get("max_abs_path_error_m")),
                "abs_cycles": int(cl.get("abs_cycles") or 0),
            }
        )
    t = pd.DataFrame(rows)
    if len(t):
        t["prevented"] = t["open_rolled_over"] & ~t["rolled_over"]
        t["nuisance"] = t["intervened"] & ~t["open_lift"]
    return t


def closed_loop_scores(table: pd.DataFrame, controllers: Iterable[str] | None = None) -> pd.DataFrame:
    """Per controller and sensor profile (``SCORE_COLUMNS``); controllers in the order given (default: as
    they appear)."""
    if table is None or not len(table):
        return pd.DataFrame(columns=[c for c, _ in SCORE_COLUMNS])
    order = list(controllers) if controllers is not None else list(pd.unique(table["controller"]))
    out = []
    for ctrl in order:
        for sens in pd.unique(table["sensors"]):
            t = table[(table["controller"] == ctrl) & (table["sensors"] == sens)]
            if not len(t):
                continue
            n_open, n_prev = int(t["open_rolled_over"].sum()), int(t["prevented"].sum())
            safe = ~t["open_lift"]
            n_safe, n_nuis = int(safe.sum()), int(t["nuisance"].sum())
            iv = t[t["intervened"]]
            out.append(
                {
                    "controller": ctrl,
                    "sensors": sens,
                    "runs": len(t),
                    "open_rollovers": n_open,
                    "prevented": n_prev,
                    "prevented_text": f"{n_prev} / {n_open}",
                    "rolled": int(t["rolled_over"].sum()),
                    "safe_runs": n_safe,
                    "nuisance": n_nuis,
                    "nuisance_text": f"{n_nuis} / {n_safe}",
                    "intervened": len(iv),
                    "lead_median_s": float(np.nanmedian(iv["lead_s"])) if iv["lead_s"].notna().any() else math.nan,
                    "speed_lost_mean_kmh": float(iv["speed_lost_kmh"].mean()) if len(iv) else math.nan,
                    "path_dev_mean_m": float(iv["path_dev_beyond_open_m"].mean()) if len(iv) else math.nan,
                }
            )
    return pd.DataFrame(out)


def write_closed_loop_csv(out_dir: Any, summaries: Mapping[str, Mapping[str, Any]]) -> pd.DataFrame:
    """Write ``closed_loop.csv`` (``closed_loop_table``) into a campaign's folder when it has closed-loop runs
    with their twins; returns the table (empty: nothing written)."""
    from pathlib import Path

    from testbed.io.files import atomic_write

    table = closed_loop_table(summaries)
    if len(table):
        text = table.to_csv(index=False, float_format="%.6g")
        atomic_write(Path(out_dir) / CLOSED_LOOP_CSV, lambda f: f.write(text.encode()))
    return table
