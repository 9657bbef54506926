"""The estimators' outputs on 333 real samples against the numbers recorded before the speed-up of issue 14.

``data/estimator_reference.json`` (written by ``data/make_reference.py`` with the code of commit 182045e)
holds three sample segments (a lane change, a spiral to rollover with realistic sensors, and a perturbed
segment with dropouts, rejected spikes, a gap, jitter and a re-initialisation) and, per estimator, every
output of every sample and the final counts. A faster implementation must reproduce them: values to
1e-9 (rounding, since the arithmetic is reordered), flags and counts exactly.
"""

import json
import math
from pathlib import Path

import pytest

from estimators.nominal import NominalParams
from estimators.registry import resolve_estimator

DATA = json.loads((Path(__file__).parent / "data" / "estimator_reference.json").read_text())
FIELDS = DATA["fields"]
OUTPUTS = DATA["outputs"]
CASES = [(seg, name) for seg, v in DATA["segments"].items() for name in v["expected"]]


def _same(a: float, b: float) -> bool:
    if isinstance(b, bool) or isinstance(a, bool):
        return a is b or a == b
    if math.isnan(b):
        return math.isnan(a)
    return abs(a - b) <= 1e-9


@pytest.mark.parametrize(("segment", "name"), CASES, ids=[f"{s}-{n}" for s, n in CASES])
def test_outputs_match_the_recorded_reference(segment, name):
    seg = DATA["segments"][segment]
    expected = seg["expected"][name]
    est = resolve_estimator(name)(NominalParams(), dt_s=0.1)
    est.reset()
    for k, (row, want) in enumerate(zip(seg["samples"], expected["outputs"], strict=True)):
        e = est.step(dict(zip(FIELDS, row, strict=True)))
        got = [getattr(e, o) for o in OUTPUTS]
        bad = [(o, g, w) for o, g, w in zip(OUTPUTS, got, want, strict=True) if not _same(g, w)]
        assert not bad, f"{segment} sample {k}: {bad}"
        for o, g in zip(OUTPUTS, got, strict=True):
            if o.endswith("_valid"):
                assert isinstance(g, bool), (o, g)
    for attr, counts in expected["counts"].items():
        assert dict(getattr(est, attr)) == counts, attr
