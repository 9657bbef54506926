"""Per-sample cost of the estimators over a run's samples (``estimator_costs``)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, cast

from testbed.bench.clock import Clock, median
from testbed.bench.sizes import BenchError

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["estimator_costs"]


def estimator_costs(
    samples: pd.DataFrame, *, estimator_rate_hz: float = 10.0, repeats: int = 5, names: Iterable[str] | None = None
) -> dict[str, dict[str, float]]:
    """CPU seconds per sample of each estimator (default: every built-in) over ``samples`` (a
    ``RunResult.samples`` table), built as ``testbed.experiment.run`` builds it; the **best of ``repeats``
    passes** (the code is deterministic: another process, a cache eviction or a frequency step only adds time to
    a pass, so the fastest pass is the estimate of the code's own cost; ``*_median`` keep the median beside it).
    ``cpu_s_per_sample`` is the process's CPU time (BLAS helper threads included: what the machine
    pays), ``thread_cpu_s_per_sample`` the calling thread's; on one BLAS thread, as the runs and replay
    run estimators (``estimators.run_estimator``: otherwise idle BLAS threads spinning are counted)."""
    from estimators.nominal import NominalParams
    from estimators.registry import registry, resolve_estimator
    from estimators.tables import _one_blas_thread

    if len(samples) == 0:
        raise BenchError("estimator_costs needs at least one sample")
    # the samples' columns are strings: the records are what an estimator's step takes
    records = cast("list[dict[str, Any]]", samples.to_dict("records"))
    out: dict[str, dict[str, float]] = {}
    for name in sorted(registry()) if names is None else list(names):
        cls = resolve_estimator(name)
        est = cls(NominalParams(), dt_s=1.0 / estimator_rate_hz)
        per, per_thread = [], []
        for _ in range(repeats):
            est.reset()
            with _one_blas_thread():  # as every run and replay runs them (estimators.run_estimator)
                clk = Clock()
                for rec in records:
                    est.step(rec)
                cpu, _wall = clk.stop()
            per.append(clk.process / len(records))
            per_thread.append(cpu / len(records))
        out[name] = {
            "cpu_s_per_sample": min(per),
            "thread_cpu_s_per_sample": min(per_thread),
            "cpu_s_per_sample_median": median(per),
            "thread_cpu_s_per_sample_median": median(per_thread),
            "samples": len(records),
            "repeats": repeats,
        }
    return out
