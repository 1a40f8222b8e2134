"""Sub-particle-scale (SPS) mist model: droplets shed by the breaking jet.

``run_mist(cfg)`` computes the front and back mist clouds at several ages
(:mod:`sim.mist.model`), once per source class (:mod:`sim.mist.sources`:
classes of births along the jet, pool splashes); ``write_mist`` /
``read_mist`` are the file format and ``cloud_class`` the class of a birth
place (:mod:`sim.mist.io`). Importing this package, or :mod:`sim.mist.io`, compiles
no numba kernel: the model is loaded on first use.
"""

from __future__ import annotations

import importlib

#: every public name, with the module it lives in; each loads on first use, so that
#: importing :mod:`sim.mist.io` (which runs this file first) loads no configuration
_LAZY = {"MistConfig": ".config", "MistClouds": ".io", "cloud_class": ".io", "jet_to_plane": ".io",
         "read_mist": ".io", "write_mist": ".io", "run_mist": ".model", "boundary_layer": ".boundary_layer"}

__all__ = list(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module 'sim.mist' has no attribute '{name}'")
