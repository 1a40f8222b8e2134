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


def _keep_freed_memory() -> bool:
    """Let glibc's malloc keep freed memory for the next allocations instead of handing it back.

    A step allocates and frees arrays of up to a few MB (the rooms of a
    neighbour list, the pairs at ``r*``, the matrix). By default glibc serves
    the larger ones with fresh pages (or trims them off the heap when freed),
    and every fresh page is a fault on its first write: 150-170 faults a step
    of the 11k-particle dam break, about 3 us each on this machine. With
    blocks up to 64 MB from the heap and up to 128 MB kept at its top: 41 a
    step (the output thread's), and 0.4 s of the dam break 5-10 % faster
    (12.7 / 11.5 against 13.3 / 12.8 s in alternating runs). A process keeps
    up to 128 MB of freed memory it would otherwise return. Not on other C
    libraries, and not when the user tunes malloc
    (``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_``,
    ``GLIBC_TUNABLES``). Returns whether it was set.
    """
    import ctypes
    import sys

    if not sys.platform.startswith("linux") or any(
            k in os.environ for k in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "GLIBC_TUNABLES")):
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
    return bool(mallopt(M_MMAP_THRESHOLD, 64 << 20)) and bool(mallopt(M_TRIM_THRESHOLD, 128 << 20))


#: whether :func:`_keep_freed_memory` took effect in this process
MALLOC_TUNED = _keep_freed_memory()

JIT = dict(cache=True, nogil=True, fastmath=False)
JIT_PARALLEL = dict(cache=True, nogil=True, fastmath=False, parallel=True)
