"""Gallery scripts of the mist model, run at their ``--quick`` size.

Tolerances: the plotted intensity curves are (10)-(12) exactly (1e-12); the
sampled r.m.s. markers agree with them within 3 standard errors of an r.m.s.
of 2,000 normals (``3 / sqrt(2 * 2000)`` relative); the clouds' spread must
grow with age (strictly, front along x and back across the jet).
"""

import importlib.util
import math
import pathlib

import numpy as np
import pytest

GALLERY = pathlib.Path(__file__).resolve().parents[1] / "gallery"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, GALLERY / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fig2_turbulence_quick(tmp_path):
    """Fig. 2: PNG written; curves are 2.3, 1.27, 1.63 exp(-y/delta); markers within 3 sigma."""
    mod = _load("fig2_turbulence")
    assert mod.main(["--quick", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "fig2_turbulence.png").stat().st_size > 10_000
    d = np.load(tmp_path / "fig2_turbulence.npz")
    want = np.outer(np.exp(-d["y_over_delta"]), [2.3, 1.27, 1.63])
    np.testing.assert_allclose(d["sigma_over_ustar"], want, rtol=1e-12)
    ref = np.outer(np.exp(-d["sample_y_over_delta"]), [2.3, 1.27, 1.63])
    tol = 3 / math.sqrt(2 * mod.QUICK_N_SAMPLE)
    for name in ("rms_ou", "rms_paper"):
        assert np.all(np.abs(d[name] / ref - 1) < tol), name
    assert d["U_over_Us"][0] == 1.0 and np.all(d["U_over_Us"][d["y_over_delta"] >= 1.0] == 0.0)


def test_fig3_mist_clouds_quick(tmp_path):
    """Fig. 3: PNG written; the front cloud's std along x and the back cloud's std across the
    jet grow with age, and the front cloud stays thinner across the jet than the back one."""
    mod = _load("fig3_mist_clouds")
    assert mod.main(["--quick", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "fig3_mist_clouds.png").stat().st_size > 10_000
    d = np.load(tmp_path / "fig3_mist_clouds.npz")
    assert d["front"].shape == (len(mod.QUICK_AGES), mod.QUICK_N_MIST, 3)
    assert np.all(np.diff(d["front_std"][:, 0]) > 0)
    assert np.all(np.diff(d["back_std"][:, 1]) > 0)
    assert np.all(d["front_std"][:, 1] < d["back_std"][:, 1])
