"""Physics validation (``testbed.validate``): the quick subset of ``llt-testbed validate``, run once.

The module-scoped fixture runs ``run_validation(quick=True)`` (about 1.5 min of CPU: tilt tables and
statics for full, upward and downward, the steady 100 m circle for full, a 10 s lane change at 1 ms
and 0.5 ms and once more for determinism), and each test asserts one family of its checks. The
tolerances are the module's constants, justified there; nothing here is tuned to the results.
"""

import json
import math
from types import SimpleNamespace

import pytest

pytest.importorskip("pybullet")

from testbed import rollplane, validate  # noqa: E402
from testbed.params import default_vehicle  # noqa: E402


@pytest.fixture(scope="module")
def report():
    return validate.run_validation(quick=True)


def _checks(report, prefix):
    found = [c for c in report.checks if c.name.startswith(prefix)]
    assert found, f"no check named {prefix}..."
    return found


def _assert_pass(checks):
    bad = [f"{c.name}: {c.value:.5g} (limit {c.limit})" for c in checks if not c.passed]
    assert not bad, "; ".join(bad)


def test_every_stage_completed(report):
    assert report.details["errors"] == {}
    assert set(report.srt_g) == set(validate.TILT_LOADINGS_QUICK)


@pytest.mark.parametrize("loading", validate.TILT_LOADINGS_QUICK)
def test_statics_at_rest(report, loading):
    _assert_pass(_checks(report, f"rest[{loading}]"))


@pytest.mark.parametrize("loading", validate.TILT_LOADINGS_QUICK)
def test_tilt_srt_agrees_with_the_roll_plane_model(report, loading):
    _assert_pass(_checks(report, f"tilt[{loading}] SRT vs model"))


def test_tilt_srt_falls_with_cg_height_and_stays_below_ssf(report):
    _assert_pass(_checks(report, "tilt SRT order"))
    _assert_pass(_checks(report, "tilt[full] SRT (g) below the model's SSF"))


def test_full_load_tilt_srt_window(report):
    (check,) = _checks(report, "tilt[full] SRT (g) in window")
    lo, hi = validate.FULL_SRT_WINDOW_G
    model = rollplane.tilt_threshold_g(default_vehicle("full"), level=validate.LIFT_LEVEL)
    if check.passed:
        return
    # Outside the window: acceptable only as the documented deviation, i.e. when the closed-form model of
    # the same parameters is outside it too (the parameters, not the simulator, set the SRT), and the
    # check says so. Any other failure is a real one.
    assert not lo <= model <= hi, f"simulator SRT {check.value:.4f} g outside the window the model meets"
    assert check.deviation and "eq. 16" in check.deviation


def test_a_documented_deviation_does_not_gate_but_any_other_failure_does():
    ok = validate.Check("a", 1.0, "<= 2", True)
    deviation = validate.Check("b", 3.0, "<= 2", False, "the specification conflicts with the paper")
    failure = validate.Check("c", 3.0, "<= 2", False)
    assert validate.ValidationReport(checks=(ok, deviation), srt_g={}).passed
    assert not validate.ValidationReport(checks=(ok, deviation, failure), srt_g={}).passed
    table = validate.format_table(validate.ValidationReport(checks=(ok, deviation), srt_g={}))
    assert "DEVIATION" in table and "the specification conflicts" in table
    assert validate.ValidationReport(checks=(deviation,), srt_g={}).to_dict()["checks"][0]["passed"] is False


def test_paper_eq16_bound_on_the_srt():
    from scipy.optimize import brentq

    ay = brentq(lambda a: rollplane.paper_eq16_llt(a) - 1.0, 0.5, 5.0)
    assert ay / 9.81 == pytest.approx(validate.PAPER_EQ16_SRT_G, abs=1e-3)   # the constant is rounded to 3 digits


def test_steady_circle_matches_the_roll_plane_model(report):
    _assert_pass(_checks(report, "steady[full]"))
    pts = report.details["steady"]["full"]["points"]
    assert len(pts) == len(validate.STEADY_FRACTIONS)
    assert all(p["llt_b_sim"] > 0 for p in pts)                     # left circle: LLT_B > 0
    assert all(b["ay_g"] > a["ay_g"] for a, b in zip(pts, pts[1:]))  # the speed steps raise A_y


def test_halving_the_time_step(report):
    _assert_pass(_checks(report, "dt 1 ms vs 0.5 ms"))
    assert not report.details["dt_halving"]["rolled_over_1ms"]


def test_determinism(report):
    _assert_pass(_checks(report, "determinism"))


def test_report_serialises_to_the_documented_json(report, tmp_path):
    path = tmp_path / "v.json"
    # the table and the JSON of the report already computed (no second validation)
    text = validate.format_table(report)
    assert "pass" in text and "tilt SRT (g)" in text
    data = report.to_dict()
    path.write_text(json.dumps(data))
    back = json.loads(path.read_text())
    assert [c["name"] for c in back["checks"]] == [c.name for c in report.checks]
    assert set(back["checks"][0]) == {"name", "value", "limit", "passed"}
    assert back["srt_g"].keys() == report.srt_g.keys()


# --------------------------------------------------------------------------------------------------
# The command-line layer on a synthetic report (fast, no simulation)
# --------------------------------------------------------------------------------------------------
def _fake_report(passed: bool):
    return validate.ValidationReport(
        checks=(validate.Check("a", 0.001, "<= 0.005", True), validate.Check("b", math.nan, "no error", passed)),
        srt_g={"full": 0.24}, srt_model_g={"full": 0.241}, srt_steady_model_g={"full": 0.243},
        ssf={"full": 0.347}, details={"errors": {}}, wall_time_s=1.0)


@pytest.mark.parametrize("passed, status", [(True, 0), (False, 1)])
def test_cli_exit_status_and_json(monkeypatch, tmp_path, capsys, passed, status):
    monkeypatch.setattr(validate, "run_validation", lambda **kw: _fake_report(passed))
    path = tmp_path / "out.json"
    assert validate.cli_validate(SimpleNamespace(json=str(path))) == status
    out = capsys.readouterr().out
    assert ("FAIL" in out) is (not passed)
    data = json.loads(path.read_text())
    assert data["checks"][1] == {"name": "b", "value": None, "limit": "no error", "passed": passed}
    assert data["srt_g"] == {"full": 0.24}


def test_unknown_stage_is_named():
    with pytest.raises(ValueError, match="unknown validation stage 'tilts'"):
        validate.run_validation(stages=("tilts",))
