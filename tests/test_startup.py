"""What the commands load before they work: the module sets of a fresh process.

A command's start-up is the libraries it imports before its own work, so the
check is the set of modules in ``sys.modules`` after importing a command line
and after ``--help`` or ``params``: none of the heavy libraries (numba,
PyVista/VTK, scikit-image, scipy.ndimage, Dask, meshio, matplotlib) and none
of the solver. Each case runs in its own fresh interpreter, since this
process has loaded them all. (Times are measured by
``benchmarks/bench_startup.py``, not asserted here: they depend on the load.)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

HEAVY = ("numba", "llvmlite", "pyvista", "vtk", "vtkmodules", "skimage", "scipy.ndimage", "scipy.spatial",
         "dask", "distributed", "meshio", "matplotlib", "PIL", "imageio", "pyamg", "tqdm")
SOLVER = ("sim.mps", "sim.simulation", "sim.kernels", "sim.mist.model")


def loaded_after(code: str) -> list[str]:
    """The modules of :data:`HEAVY` and :data:`SOLVER` a fresh interpreter holds after ``code``."""
    probe = (f"import contextlib, io, json, sys\n"
             f"with contextlib.redirect_stdout(io.StringIO()):\n"
             f"    try:\n" + "".join(f"        {line}\n" for line in code.splitlines()) +
             f"    except SystemExit:\n        pass\n"
             f"names = {list(HEAVY + SOLVER)!r}\n"
             f"print(json.dumps([m for m in names if m in sys.modules]))\n")
    r = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("code", [
    "import falling_water.cli",
    "import sim.cli",
    "import mistviz.cli",
    "import sim, mistviz",
    "from falling_water.cli import main; main(['--help'])",
    "from falling_water.cli import main; main(['--version'])",
    "from falling_water.cli import main; main(['params', 'falling_water'])",
    "from falling_water.cli import main; main(['params', 'mist'])",
    "from sim.cli import main; main(['--help'])",
    "from sim.cli import main; main(['run', '--help'])",
    "from mistviz.cli import main; main(['--help'])",
    "from falling_water.cli import main; main(['render', '--help'])",
    "from falling_water.cli import main; main(['breakup', '--help'])",
    "from falling_water.cli import main; main(['demo', '--help'])",
    "from falling_water.cli import main; main(['warmup', '--help'])",
])
def test_help_and_params_load_no_heavy_library_and_no_solver(code):
    assert loaded_after(code) == []


def test_the_probe_sees_a_heavy_import():
    """The check itself: a command line that did load numba or the solver would be caught."""
    assert loaded_after("import numba") == ["numba", "llvmlite"]
    assert "sim.mps" in loaded_after("import sim.mps")
