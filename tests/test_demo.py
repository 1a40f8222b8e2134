"""`make demo`'s script at a tiny size: every stage runs and the stills show water.

The run is the plunge-pool scene (``preset = "quick_pool"``, ``pool = "basin"`` in its run.toml)
and the stills are rendered with ``--view eye``.

Checks (tolerances): both stills exist at the asked size; each differs from
its background-only render on more than 2 % of the pixels (the water and
mist are drawn); the two backends agree on the background (SSIM > 0.9,
written by the comparison script); breakup.json and mist.npz were written.
"""

import json
import re

import numpy as np



def test_demo_quick_pipeline():
    # `gallery/demo.py --quick --run RUN --out OUT`, started at collection (tests/background.py)
    import background

    code, stdout, stderr, folder = background.wait("demo")
    run, out = folder / "run", folder / "out"
    assert code == 0, stdout[-2000:] + stderr[-2000:]
    from mistviz.backends.common import read_png

    assert set(json.loads((run / "breakup.json").read_text())) >= {"U_s", "theta", "x_fws"}
    # the demo's run lands in the plunge pool (preset quick_pool) and its stills use the eye view
    toml = (run / "run.toml").read_text()
    assert re.search(r'^pool = "basin"', toml, re.M) and re.search(r'^preset = "quick_pool"', toml, re.M)
    assert "--view eye" in stdout
    with np.load(run / "mist.npz") as z:
        assert z["front"].shape[1] == 100
    for name in ("raster", "povray"):
        img = read_png(out / f"falling_water_{name}_quick.png")
        assert img.shape[:2] == (180, 320)
        fg = read_png(out / f"compare_{name}.png").astype(float)
        bg = read_png(out / f"compare_{name}_background.png").astype(float)
        changed = np.mean(np.abs(fg - bg).max(axis=-1) > 10)
        assert changed > 0.02, f"{name}: only {changed:.1%} of the pixels show water or mist"
    text = (out / "compare_raster_povray.txt").read_text()
    ssim_bg = float(re.search(r"background only:\s+SSIM ([0-9.]+)", text).group(1))
    assert ssim_bg > 0.9
