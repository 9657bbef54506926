"""Optimisation must not change the physics: a reference run before and after (issue "Performance").

``tests/data/reference_dlc_full_080.npz`` (contact="bullet", the default) and
``reference_dlc_full_080_spring.npz`` (contact="spring") were recorded with the code as it stood before
the hot-path rewrite (commit 5e8df1f): ``simulate(RunConfig("dlc", "full", 80, duration_s=8.0,
estimators=()))``, the whole ``RunResult.timeseries`` (every truth column, the tyre forces and the ideal
sensor fields, float64) and the tractor and trailer poses, 801 samples at 100 Hz after 2 s of settling.

The current code must reproduce them. Tolerances: see ``_TOL``.
"""

from pathlib import Path

import numpy as np
import pytest

from testbed.config import RunConfig
from testbed.run import simulate

DATA = Path(__file__).parent / "data"
CONFIG = RunConfig("dlc", "full", 80, duration_s=8.0, estimators=())
FILES = {"bullet": "reference_dlc_full_080.npz", "spring": "reference_dlc_full_080_spring.npz"}

# Bit-identical: the same operations in the same order on the same inputs, and PyBullet is
# deterministic for a fixed sequence of calls (the recording was reproduced bit for bit).
_TOL = {"bullet": 0.0, "spring": 0.0}


def _reference(contact: str):
    d = np.load(DATA / FILES[contact])
    return ([str(c) for c in d["columns"]], d["values"], [str(c) for c in d["pose_columns"]], d["poses"])


@pytest.fixture(scope="module", params=["bullet", "spring"])
def pair(request):
    contact = request.param
    return contact, _reference(contact), simulate(CONFIG, contact=contact)


def test_reference_run_timeseries_is_reproduced(pair):
    contact, (cols, values, _, _), result = pair
    ts = result.timeseries
    assert list(ts.columns) == cols
    got = ts.to_numpy(dtype=np.float64)
    assert got.shape == values.shape
    tol = _TOL[contact]
    for j, c in enumerate(cols):
        # the scale of a column (its largest magnitude) makes one relative tolerance fit N, rad and m
        scale = max(float(np.max(np.abs(values[:, j]))), 1e-300)
        err = float(np.max(np.abs(got[:, j] - values[:, j])))
        assert err <= tol * scale, f"{contact}: column {c} differs by {err:.3g} (scale {scale:.3g}, tol {tol:g})"


def test_reference_run_poses_and_events_are_reproduced(pair):
    contact, (_, _, pcols, poses), result = pair
    got = result.poses[pcols].to_numpy(dtype=np.float64)
    tol = _TOL[contact]
    scale = np.maximum(np.max(np.abs(poses), axis=0), 1e-300)
    err = np.max(np.abs(got - poses), axis=0)
    assert np.all(err <= tol * scale), f"{contact}: poses differ by up to {dict(zip(pcols, err.tolist()))}"
    # the recorded run: no rollover, four manoeuvre phases, the full 8 s
    assert result.summary["rolled_over"] is False
    assert result.summary["duration_recorded_s"] == pytest.approx(8.0, abs=1e-12)
    assert [e.time_s for e in result.events if e.kind == "phase"] == pytest.approx([0.0, 1.01, 2.93, 6.78], abs=1e-9)
