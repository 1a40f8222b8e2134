"""The one place that sets the JIT flags of every kernel.

Use ``@njit(**JIT)`` for serial kernels and ``@njit(**JIT_PARALLEL)`` where a
``prange`` loop pays. ``fastmath`` is off: the PPE and the log law are
sensitive to reassociation and NaN checks must keep working.
"""

JIT = dict(cache=True, nogil=True, fastmath=False)
JIT_PARALLEL = dict(cache=True, nogil=True, fastmath=False, parallel=True)
