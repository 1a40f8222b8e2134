"""The one place that sets the JIT flags of every kernel.

Use ``@njit(**JIT)`` for serial kernels and ``@njit(**JIT_PARALLEL)`` where a
``prange`` loop pays. ``fastmath`` is off: the PPE and the log law are
sensitive to reassociation and NaN checks must keep working.
"""

import os

# OpenMP worker threads that spin between parallel regions took the second core
# from the serial code around them (the CG solve above all): a 17k-particle
# falling-water step took 74 ms with spinning workers, 40 ms with sleeping ones;
# a short spin (GOMP_SPINCOUNT 1e4 to 1e6) was still 1.3-2.3x slower than none.
# Waking sleeping workers costs about 80 us a parallel region here, so loops
# of a few microseconds of work stay serial. Set before numba starts its
# OpenMP layer (at the first parallel call).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

JIT = dict(cache=True, nogil=True, fastmath=False)
JIT_PARALLEL = dict(cache=True, nogil=True, fastmath=False, parallel=True)
