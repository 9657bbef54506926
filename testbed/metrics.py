"""Error metrics between true and estimated LLT (estimators.md, "What the paper reports")."""

from __future__ import annotations

import numpy as np

__all__ = ["rms_error"]


def rms_error(truth, estimate) -> float:
    """R.m.s. of (estimate − truth) over the samples where both are finite (the paper's metric).

    Returns ``nan`` when no sample is usable (an estimator that does not estimate the signal).
    """
    t = np.asarray(truth, dtype=float)
    e = np.asarray(estimate, dtype=float)
    if t.shape != e.shape:
        raise ValueError(f"truth and estimate differ in shape: {t.shape} vs {e.shape}")
    ok = np.isfinite(t) & np.isfinite(e)
    if not ok.any():
        return float("nan")
    d = e[ok] - t[ok]
    return float(np.sqrt(np.mean(d * d)))
