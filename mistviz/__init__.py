"""mistviz: the particle-system picture of falling water.

A 2D particle snapshot becomes a backend-neutral :class:`mistviz.scenegraph.Scene`
(:func:`build_scene`): the water outline, its pseudo-3D slab, water beads on
the surface particles and the mist of the isolated ones. Render backends live
in :mod:`mistviz.backends`. Importing this package loads nothing heavy; the
names below load on first use.
"""

from __future__ import annotations

import sim as _sim      # noqa: F401  (points numba's caches at the user's cache folder, sim.cache)

_LAZY = {
    "scene": ("mistviz.api", "scene"),
    "render": ("mistviz.api", "render"),
    "plotter": ("mistviz.api", "plotter"),
    "build_scene": ("mistviz.build", "build_scene"),
    "scene_for_run": ("mistviz.build", "scene_for_run"),
    "load_particles": ("mistviz.io", "load_particles"),
    "export_scene": ("mistviz.export", "export_scene"),
}

__all__ = list(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        return getattr(importlib.import_module(mod), attr)
    raise AttributeError(f"module 'mistviz' has no attribute {name!r}")
