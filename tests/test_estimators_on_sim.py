"""The estimators on simulator output: DLC, full load, 60 km/h, ideal sensors (one 15 s run, shared).

Skipped only while ``testbed.run`` does not exist; once it does, an import error in it is a failure.
The r.m.s. target 0.10 for kamnik2003's LLT_B is the issue's acceptance criterion (the paper's Fig. 8
bars at full load are of that order).
"""

import importlib
import importlib.util

import numpy as np
import pytest

if importlib.util.find_spec("testbed.run") is None:
    pytest.skip("testbed.run (the simulator loop) is not there yet", allow_module_level=True)

from testbed.config import RunConfig  # noqa: E402
from testbed.metrics import rms_error  # noqa: E402

pytestmark = pytest.mark.slow

ESTIMATORS = ("kamnik2003", "static_ay", "roll_plane_kf")


@pytest.fixture(scope="module")
def dlc_full_60():
    run = importlib.import_module("testbed.run")
    cfg = RunConfig(manoeuvre="dlc", loading="full", speed_kmh=60.0, sensors="ideal", estimators=ESTIMATORS)
    return run.simulate(cfg)


def test_kamnik2003_tracks_truth_llt_b(dlc_full_60):
    res = dlc_full_60
    est = res.estimates["kamnik2003"]
    truth = res.samples["llt_b_true"].to_numpy()
    assert len(est) == len(truth) and np.isfinite(est["llt_b"]).all()
    assert np.ptp(truth) > 0.3                         # the manoeuvre really transfers load
    assert rms_error(truth, est["llt_b"].to_numpy()) < 0.10


@pytest.mark.parametrize("name", ESTIMATORS)
def test_every_estimator_has_the_sign_of_the_truth(dlc_full_60, name):
    # Sign or frame errors show as a negative correlation; every estimator must correlate positively
    # with the truth on the signals it estimates (r > 0.8 is far from any sign flip).
    res = dlc_full_60
    est = res.estimates[name]
    for sig in ("llt_a", "llt_b"):
        e = est[sig].to_numpy()
        ok = np.isfinite(e)
        if not ok.any():
            continue
        t = res.samples[f"{sig}_true"].to_numpy()
        r = np.corrcoef(t[ok], e[ok])[0, 1]
        assert r > 0.8, (name, sig, r)


def test_llt_a_is_valid_under_traction(dlc_full_60):
    # Constant speed is held by drive torque, so the slips carry information most of the time.
    valid = dlc_full_60.estimates["kamnik2003"]["llt_a_valid"].to_numpy()
    assert valid.mean() > 0.9
