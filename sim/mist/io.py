"""The mist cloud file ``mist.npz``: writer AND reader (no numba needed to read).

Frame
-----
Positions and velocities are in the jet frame at the breakup point, moving
with the jet surface (the paper's frame, Gotoh et al. 2003 Fig. 1): origin at
the release point, ``x`` along the jet (direction of ``U_s``), ``y`` normal
to the jet surface into the air, ``z`` spanwise (across the slab). A droplet
moving with the jet has zero velocity; the still air far from the jet moves at
``-U_s`` along ``x``. Positions relative to the fixed breakup point in the
still air are ``x + U_s * age``; velocities in the still air, ``vx + U_s``.
``front`` is the upper (front) side of the nappe, ``back`` the lower side;
:func:`jet_to_plane` turns either into the simulation plane.

Format (``format_version = 1``), keys of the ``.npz``
-----------------------------------------------------
==============  =======  =========  ==========================================
key             dtype    shape      meaning (unit)
==============  =======  =========  ==========================================
format_version  int64    ()         1
ages            float64  (K,)       cloud ages, increasing, ages[0] = 0 (s)
front, back     float64  (K, N, 3)  droplet positions, jet frame (m)
front_vel,      float64  (K, N, 3)  droplet velocities, jet frame (m/s)
back_vel
d_m             float64  ()         droplet diameter (m)
U_s             float64  ()         jet surface velocity (m/s)
theta           float64  ()         jet angle below the horizontal (deg)
x_fws           float64  ()         distance from the crest (m)
delta           float64  ()         air boundary-layer thickness (m)
u_star          float64  ()         friction velocity (m/s), 0 without a layer
weight          float64  ()         real droplets per mist particle
seed            int64    ()         seed of the random streams
turbulence      str      ()         ``ou``, ``paper`` or ``none``
dt              float64  ()         largest time step (s)
d               float64  ()         MPS particle diameter (m)
y0              float64  ()         release height above the surface (m)
front_hits,     int64    (N,)       reflections at the jet surface per droplet
back_hits
config          str      ()         the resolved parameters as TOML
==============  =======  =========  ==========================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UserError
from ..io import atomic_path

FORMAT_VERSION = 1
SIDES = ("front", "back")
_FLOATS = ("d_m", "U_s", "theta", "x_fws", "delta", "u_star", "weight", "dt", "d", "y0")
_REQUIRED = ("format_version", "ages", "front", "back", "front_vel", "back_vel", "d_m", "U_s",
             "theta", "x_fws", "delta", "u_star", "weight", "seed", "turbulence")


@dataclass(frozen=True, kw_only=True)
class MistClouds:
    """Mist clouds of the front and back sides at several ages (see the module docstring)."""

    ages: np.ndarray
    front: np.ndarray
    back: np.ndarray
    front_vel: np.ndarray
    back_vel: np.ndarray
    d_m: float
    U_s: float
    theta: float
    x_fws: float
    delta: float
    u_star: float
    weight: float
    seed: int
    turbulence: str
    dt: float = float("nan")
    d: float = float("nan")
    y0: float = float("nan")
    front_hits: np.ndarray | None = None
    back_hits: np.ndarray | None = None
    config: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_mist(self) -> int:
        return int(self.front.shape[1])

    def positions(self, side: str) -> np.ndarray:
        """``(K, N, 3)`` positions of ``side`` (``front`` or ``back``)."""
        if side not in SIDES:
            raise UserError(f"Side must be 'front' or 'back', not '{side}'.")
        return self.front if side == "front" else self.back

    def velocities(self, side: str) -> np.ndarray:
        """``(K, N, 3)`` velocities of ``side``."""
        self.positions(side)  # validates the name
        return self.front_vel if side == "front" else self.back_vel

    def cloud(self, side: str, age: float) -> np.ndarray:
        """``(N, 3)`` positions of ``side`` at the stored age nearest to ``age``
        (ages beyond the last one give the last cloud)."""
        k = int(np.argmin(np.abs(self.ages - float(age))))
        return self.positions(side)[k]


def jet_to_plane(points: np.ndarray, theta: float, side: str) -> np.ndarray:
    """Rotate jet-frame offsets into the simulation plane (x horizontal, y up, z across).

    With the jet at ``theta`` degrees below the horizontal, the jet direction
    is ``(cos t, -sin t)``; the front normal (into the air above the nappe) is
    ``(sin t, cos t)`` and the back normal ``-(sin t, cos t)``. ``z`` is kept.

    Parameters
    ----------
    points : (..., 3) jet-frame offsets (m) or velocities.
    theta : jet angle below the horizontal (deg).
    side : ``front`` or ``back``.
    """
    if side not in SIDES:
        raise UserError(f"Side must be 'front' or 'back', not '{side}'.")
    t = np.deg2rad(theta)
    ex = np.array([np.cos(t), -np.sin(t)])
    ey = np.array([np.sin(t), np.cos(t)]) * (1.0 if side == "front" else -1.0)
    p = np.asarray(points, dtype=np.float64)
    out = np.empty_like(p)
    out[..., 0] = p[..., 0] * ex[0] + p[..., 1] * ey[0]
    out[..., 1] = p[..., 0] * ex[1] + p[..., 1] * ey[1]
    out[..., 2] = p[..., 2]
    return out


def write_mist(path: str | Path, clouds: MistClouds) -> Path:
    """Write ``clouds`` to ``path`` (``mist.npz``) atomically; return the path."""
    path = Path(path)
    data: dict[str, Any] = {
        "format_version": np.int64(FORMAT_VERSION),
        "ages": np.asarray(clouds.ages, dtype=np.float64),
        "seed": np.int64(clouds.seed),
        "turbulence": np.str_(clouds.turbulence),
        "config": np.str_(clouds.config),
    }
    for side in SIDES:
        data[side] = np.asarray(getattr(clouds, side), dtype=np.float64)
        data[f"{side}_vel"] = np.asarray(getattr(clouds, f"{side}_vel"), dtype=np.float64)
        hits = getattr(clouds, f"{side}_hits")
        if hits is not None:
            data[f"{side}_hits"] = np.asarray(hits, dtype=np.int64)
    for k in _FLOATS:
        data[k] = np.float64(getattr(clouds, k))
    K = data["ages"].shape[0]
    for side in SIDES:
        for key in (side, f"{side}_vel"):
            if data[key].ndim != 3 or data[key].shape[0] != K or data[key].shape[2] != 3:
                raise ValueError(f"'{key}' must have shape (K, N, 3) with K = {K}, "
                                 f"not {data[key].shape}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **data)
    return path


def read_mist(path: str | Path) -> MistClouds:
    """Read a ``mist.npz`` written by :func:`write_mist` (or by ``python -m sim mist``)."""
    path = Path(path)
    if path.is_dir():
        path = path / "mist.npz"
    if not path.is_file():
        raise UserError(f"Mist file '{path}' does not exist; write it with "
                        f"`python -m sim mist --out {path.parent}`.")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise UserError(f"Mist file '{path}' cannot be read ({exc}); write it again.") from None
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise UserError(f"Mist file '{path}' lacks {', '.join(missing)}; write it again with "
                        f"`python -m sim mist`.")
    if int(data["format_version"]) != FORMAT_VERSION:
        raise UserError(f"Mist file '{path}' has format_version {int(data['format_version'])}, "
                        f"not {FORMAT_VERSION}; write it again with this version.")
    kw: dict[str, Any] = {k: float(data[k]) for k in _FLOATS if k in data}
    return MistClouds(
        ages=data["ages"], front=data["front"], back=data["back"],
        front_vel=data["front_vel"], back_vel=data["back_vel"],
        seed=int(data["seed"]), turbulence=str(data["turbulence"]),
        front_hits=data.get("front_hits"), back_hits=data.get("back_hits"),
        config=str(data.get("config", "")), **kw)
