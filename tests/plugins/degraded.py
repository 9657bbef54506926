"""Plug-in estimators for the gate's tests: deliberately worse and deliberately different copies of the
built-ins. They keep the built-in's ``name`` so that the gate compares them with its baseline, as a user's
edited ``kamnik2003`` would be."""

from dataclasses import replace

from estimators.kamnik2003 import Kamnik2003


class BiasedKamnik2003(Kamnik2003):
    """``kamnik2003`` with a +0.08 bias on LLT_B: every LLT_B r.m.s. grows by about 0.08."""

    name = "kamnik2003"

    def step(self, sample):
        est = super().step(sample)
        return replace(est, llt_b=min(1.0, est.llt_b + 0.08))


class NotAnEstimator:
    """Has neither ``step`` nor ``name``: resolving it must fail in one line."""


class NoisyKamnik2003(Kamnik2003):
    """``kamnik2003`` with ±0.1 alternating on LLT_B: zero-mean, so unlike a bias it cannot happen to
    cancel an error of the real estimator; every r.m.s. grows (by about sqrt(rms² + 0.01) − rms)."""

    name = "kamnik2003"

    def reset(self):
        super().reset()
        self._sign = 1.0

    def step(self, sample):
        est = super().step(sample)
        self._sign = -self._sign
        return replace(est, llt_b=est.llt_b + 0.1 * self._sign)
