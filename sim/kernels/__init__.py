"""Numba kernels: flat `@njit` functions on arrays, no classes and no I/O."""
