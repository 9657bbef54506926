"""The start-up a worker pays for the compiled kernels (the C extension ``testbed.sim._kernels``): its
import and the first step and snapshot over the second, measured in fresh processes. There is no cache
to load or fill: the extension is compiled once, by ``pip install`` (about 1 s of gcc)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

from testbed.bench.sizes import BenchError

__all__ = ["kernel_startup"]

# In a fresh interpreter: the simulator's other imports first (their cost is not the kernels'), then
# the extension, then the first step and snapshot less the second
_PROBE = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy, pybullet  # noqa: F401  (the simulator's imports without the kernels)
from testbed.vehicle.params import default_vehicle
from testbed.sim import kernel_arrays  # noqa: F401
t1 = time.perf_counter()
import testbed.sim._kernels  # noqa: F401  (the C extension)
t2 = time.perf_counter()
from testbed.sim.simulator import Simulator
sim = Simulator(default_vehicle("full"), 0.001, initial_speed_mps=10.0)
t3 = time.perf_counter()
sim.step(0.0, 0.0); sim.state()
t4 = time.perf_counter()
sim.step(0.0, 0.0); sim.state()
t5 = time.perf_counter()
print(json.dumps({"other_imports_s": t1 - t0, "kernel_import_s": t2 - t1, "first_call_s": (t4 - t3) - (t5 - t4),
                  "compiled": bool(sim.jit), "numba_imported": "numba" in sys.modules}))
"""


def _probe(env: dict[str, str]) -> dict[str, Any]:
    r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        tail = (r.stderr.strip().splitlines() or ["no output"])[-1]
        raise BenchError(f"the kernel start-up probe failed: {tail}")
    out: dict[str, Any] = json.loads(r.stdout.strip().splitlines()[-1])
    if not out["compiled"]:
        raise BenchError("the C extension testbed.sim._kernels is not built: run python3 -m pip install -e .")
    out["added_s"] = max(out["kernel_import_s"] + out["first_call_s"], 1e-6)
    return out


def kernel_startup(repeats: int = 3) -> dict[str, Any]:
    """Added start-up per worker (s): ``kernel_import_s`` (the extension's import) + ``first_call_s``
    (the first step and snapshot less the second), in fresh processes, the median of ``repeats``."""
    env = {k: v for k, v in os.environ.items() if k != "LLT_TESTBED_JIT"}
    runs = sorted((_probe(env) for _ in range(repeats)), key=lambda d: d["added_s"])
    return {"warm": runs[repeats // 2], "repeats": repeats}
