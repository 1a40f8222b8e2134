"""The one place that sets the JIT flags of every kernel.

Use ``@njit(**JIT)`` for serial kernels and ``@njit(**JIT_PARALLEL)`` where a
``prange`` loop pays. ``fastmath`` is off: the PPE and the log law are
sensitive to reassociation and NaN checks must keep working.
"""

import os

# OpenMP worker threads spin for a short while (GOMP_SPINCOUNT 30000, about 0.5-1 ms here) after a
# parallel region before they sleep: the step's kernels follow each other within that, and a sleeping
# worker took about 85 us to wake for each region (against 3-6 us for a spinning one), more on a busy
# host. Measured against sleeping workers (OMP_WAIT_POLICY=PASSIVE) in alternating processes
# (benchmarks/bench_step.py): the dam break's t = 0.8 s frame 1.02-1.21x as fast per round, the
# falling-water frames 1.04x (paper preset) and 1.08x (default). With the solve on one thread (as
# once, in scipy) spinning workers had made a falling-water step slower; the CG product now runs on
# the workers too. A policy or spin count set by the user is kept. Set before numba starts its OpenMP
# layer (at the first parallel call).
if "OMP_WAIT_POLICY" not in os.environ:
    os.environ.setdefault("GOMP_SPINCOUNT", "30000")

JIT = dict(cache=True, nogil=True, fastmath=False)
JIT_PARALLEL = dict(cache=True, nogil=True, fastmath=False, parallel=True)
