"""Raster against ray-traced: the two-way comparison of ``compare_backends.py``.
=============================================================================

The same script as ``gallery/compare_backends.py`` with the raster and the
POV-Ray backend by default (``--backends raster povray mitsuba`` adds the
path-traced reference), writing ``gallery/out/compare_raster_povray.txt``
and ``.png``: the name the demo and earlier instructions call. Its metrics
and options are those of ``compare_backends.py``.

Usage: ``python gallery/compare_raster_povray.py [RUN_DIR] [--frame N|last]
[--test-scene] [--quick] [--quality draft|final] [--size W H] [--backends ...]``
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

_HERE = Path(globals().get("__file__", "compare_raster_povray.py")).resolve()     # sphinx-gallery sets no __file__
_spec = importlib.util.spec_from_file_location("compare_backends", _HERE.with_name("compare_backends.py"))
_mod = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_mod)

compare, mist_mask, mist_metrics, pick_backends = _mod.compare, _mod.mist_mask, _mod.mist_metrics, _mod.pick_backends
DIFF_GAIN, MIST_LEVEL, WATER_LEVEL, QUICK_SIZE, SIZE = (_mod.DIFF_GAIN, _mod.MIST_LEVEL, _mod.WATER_LEVEL,
                                                        _mod.QUICK_SIZE, _mod.SIZE)
STEM, BACKENDS = "compare_raster_povray", ("raster", "povray")


def main(argv=None) -> int:
    return _mod.main(argv, stem=STEM, backends=BACKENDS)


if __name__ == "__main__":
    # sphinx-gallery runs a script as __main__: a SystemExit there would end the whole build
    sys.path.insert(0, str(Path(globals().get("__file__", "compare_raster_povray.py")).resolve().parent))
    import _common

    _common.exit_with(main())
