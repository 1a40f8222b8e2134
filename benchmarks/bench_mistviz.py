"""Time to build each mistviz layer for a snapshot of the paper's size.

A synthetic falling-water snapshot (d = 5 mm, about 27k particles like the
paper's 26,958): an upstream tank of water (about 13.6k particles), a nappe
leaving the crest on a ballistic path, 8 particles thick, that thins and
breaks into drops (together about 15k fluid particles; about 550 surface), about 230
isolated particles of ages 0 to 0.5 s around the broken part, and about 12k
wall particles (tank, weir body, floor). Labels come from the shared
classifier (timed too), the mist from a synthetic mist.npz dict of 500 mist
particles per cloud at 21 ages (the paper's count). Each layer is built
alone (best of ``REPEAT`` after one warm-up) and then the whole scene.

Run: ``.venv/bin/python benchmarks/bench_mistviz.py`` (about half a minute;
``--quick`` builds a quarter-size snapshot once, a few seconds).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

D = 0.005            # particle diameter (m), the paper's
REPEAT = 3
N_ISOLATED = 400
MIST_N = 500         # mist particles per cloud (the paper's)
MIST_AGES = np.linspace(0.0, 1.0, 21)
SEED = 0


def lattice(x0, x1, y0, y1, d):
    x = np.arange(x0, x1 - 1e-12, d)
    y = np.arange(y0, y1 - 1e-12, d)
    X, Y = np.meshgrid(x, y, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel()])


def falling_nappe(scale: float = 1.0, d: float = D, seed: int = SEED) -> dict:
    """A synthetic snapshot dict (see the module docstring); ``scale`` shrinks
    every length so the particle count goes as scale^2."""
    rng = np.random.default_rng(seed)
    L = lambda v: v * scale  # noqa: E731
    tank = lattice(L(-0.85), 0.0, L(0.30), L(0.70), d)
    # nappe: ballistic path from the crest (0, 0.70) at U = 1.6 m/s
    U, g = 1.6, 9.81
    s_len, thick = L(1.2), 8
    t = np.arange(0, 0.45, d / (2 * U) / scale)
    cx, cy = U * t * scale, L(0.70) - 0.5 * g * t**2 * scale
    tx, ty = np.gradient(cx), np.gradient(cy)
    nrm = np.hypot(tx, ty)
    tx, ty = tx / nrm, ty / nrm
    arc = np.concatenate([[0], np.cumsum(np.hypot(np.diff(cx), np.diff(cy)))])
    keep = np.searchsorted(arc, np.arange(0, min(arc[-1], s_len), d))
    pts = []
    for k in keep:
        frac = arc[k] / s_len
        n_th = max(1, int(round(thick * (1 - 0.8 * frac))))
        if frac > 0.55 and rng.random() < 0.35:
            continue                                            # broken into drops
        for j in range(n_th):
            off = (j - 0.5 * (n_th - 1)) * d
            pts.append((cx[k] - ty[k] * off, cy[k] + tx[k] * off))
    nappe = np.array(pts) + rng.normal(0, 0.03 * d, (len(pts), 2))
    # isolated particles around the broken part
    kk = rng.choice(keep[arc[keep] > 0.55 * s_len], N_ISOLATED)
    side = rng.choice([-1, 1], N_ISOLATED)
    dist = rng.uniform(3, 20, N_ISOLATED) * d
    iso = np.column_stack([cx[kk] - ty[kk] * side * dist, cy[kk] + tx[kk] * side * dist])
    # walls: tank bottom and back wall (3 layers), weir body (solid), floor
    walls = np.concatenate([
        lattice(L(-0.85) - 3 * d, 0.0, L(0.30) - 3 * d, L(0.30), d),
        lattice(L(-0.85) - 3 * d, L(-0.85), L(0.30), L(0.80), d),
        lattice(L(0.0), L(0.40), L(0.10), L(0.70) - d, d),
        lattice(L(-0.85) - 3 * d, L(1.10), L(-0.30), L(-0.30) + 5 * d, d),
    ])
    pos = np.concatenate([tank, nappe, iso, walls])
    kind = np.r_[np.zeros(len(tank) + len(nappe) + len(iso)), np.ones(len(walls))].astype(np.int8)
    vel = np.zeros_like(pos)
    vel[len(tank):len(tank) + len(nappe) + len(iso)] = [U, -1.0]
    from sim.classify import classify_particles

    label, n = classify_particles(pos, kind, d)
    age = np.where(label == 2, rng.uniform(0, 0.5, len(pos)), 0.0)
    return {"pos": pos, "vel": vel, "kind": kind, "label": label, "n": n, "id": np.arange(len(pos)),
            "iso_age": age, "d": d, "t": 1.0}


def synthetic_mist(seed: int = SEED) -> dict:
    rng = np.random.default_rng(seed)
    g = rng.standard_normal((MIST_N, 3))
    f = np.sqrt(MIST_AGES)[:, None, None]
    return {"ages": MIST_AGES, "front": f * g * [0.15, 0.01, 0.03], "back": f * g * [0.02, 0.08, 0.03],
            "theta": 60.0, "weight": 30.0, "d_m": 2e-4}


def best_of(fn, repeat):
    fn()  # warm-up: imports, numba cache
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="quarter-size snapshot, one repeat")
    args = ap.parse_args(argv)
    scale, repeat = (0.5, 1) if args.quick else (1.0, REPEAT)

    from sim.classify import classify_particles

    from mistviz.build import build_scene

    t0 = time.perf_counter()
    snap = falling_nappe(scale)
    t_make = time.perf_counter() - t0
    mist = synthetic_mist()
    kind, label = snap["kind"], snap["label"]
    counts = {"particles": len(kind), "fluid": int((kind == 0).sum()), "wall": int((kind != 0).sum()),
              "bulk": int((label == 0).sum()), "surface": int((label == 1).sum()),
              "isolated": int((label == 2).sum())}
    print(f"snapshot: {', '.join(f'{k} {v}' for k, v in counts.items())} (built in {t_make:.1f} s)")

    t_cls, _ = best_of(lambda: classify_particles(snap["pos"], kind, D), repeat)
    rows = [("classify (labels missing)", t_cls, f"{counts['fluid']} fluid labelled")]
    for layer in ("outline", "slab", "beads", "mist"):
        t, sc = best_of(lambda: build_scene(snap, layers=(layer,), mist=mist, seed=SEED), repeat)
        if layer in ("outline", "slab"):
            m = sc.meshes[0]
            what = f"{len(m.points)} vertices, {len(m.faces)} triangles"
        elif layer == "beads":
            what = f"{len(sc.spheres[0].centers)} spheres"
        else:
            v = sc.volumes[0]
            what = f"{len(v.points)} mist points, grid {'x'.join(map(str, v.shape))} at {v.spacing[0] * 1e3:.1f} mm"
        rows.append((layer, t, what))
    t_all, sc = best_of(lambda: build_scene(snap, mist=mist, seed=SEED), repeat)
    rows.append(("all layers", t_all, ", ".join(sc.layer_names())))

    print(f"\n{'layer':<27}{'time (s)':>10}   what")
    for name, t, what in rows:
        print(f"{name:<27}{t:>10.3f}   {what}")
    print(f"\n(best of {repeat} after a warm-up; each layer built alone, 'outline' and 'slab' each include"
          f" the coverage field and contour; times are wall clock on a shared machine)")


if __name__ == "__main__":
    main()
