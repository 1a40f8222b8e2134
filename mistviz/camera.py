"""The camera of a scene: the named views, the eye view, a camera file and the lights.

The camera looks from the +z side, 25 degrees to the +x side and 10 degrees
above, far enough that the box of its view (:func:`view_camera`: ``jet``, the
falling water from the crest to where it lands, by default; ``all``;
``pool``; ``eye``, a person on the bank) fits a 30-degree vertical field of
view at the image's aspect ratio. A key light, a sun with soft shadows in
POV-Ray, comes from the upper right front (it lights the downstream face of
a weir and the nappe's front), a sky-blue fill light (0.45, no shadows: the
sky's light) from the left (:func:`scene_lights`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.errors import UserError
from sim.state import FLUID

from .scenegraph import Camera, Light


def default_camera(lo, hi, *, view_angle: float = 30.0, azimuth: float = 25.0, elevation: float = 10.0,
                   aspect: float = 4.0 / 3.0) -> Camera:
    """A camera on the +z side that frames the box ``lo..hi`` (3-vectors, m).

    The box's extent seen from the view direction (azimuth about y from +z
    towards +x, elevation above the x-z plane) must fit the vertical field of
    view ``view_angle`` and the horizontal one at ``aspect``; 10 % margin.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = 0.5 * (lo + hi)
    hx, hy, hz = 0.5 * (hi - lo)
    az, el = np.radians(azimuth), np.radians(elevation)
    tv = np.tan(np.radians(view_angle) / 2)
    w = hx * np.cos(az) + hz * np.sin(az)
    h = hy * np.cos(el) + (hz * np.cos(az) + hx * np.sin(az)) * np.sin(el)
    dist = 1.1 * max(h / tv, w / (tv * aspect)) + hz
    direction = np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
    return Camera(position=tuple(float(v) for v in c + dist * direction),
                  focal_point=tuple(float(v) for v in c), view_up=(0.0, 1.0, 0.0), view_angle=view_angle)


def scene_lights(cam: Camera) -> tuple[Light, ...]:
    """The key light (a sun, ``SUN_SOFT`` degrees across) and the sky's fill light of a camera."""
    c = np.asarray(cam.focal_point)
    dist = float(np.linalg.norm(np.asarray(cam.position) - c))
    key = np.array([0.45, 0.8, 0.65])
    fill = np.array([-0.8, 0.3, 0.6])
    key, fill = key / np.linalg.norm(key), fill / np.linalg.norm(fill)
    return (Light(position=tuple(float(v) for v in c + dist * key), color=(1.0, 0.97, 0.92), intensity=1.0,
                  kind="directional", soft=SUN_SOFT),
            Light(position=tuple(float(v) for v in c + dist * fill), color=(0.85, 0.92, 1.0),
                  intensity=0.45, kind="directional", shadowless=True))



#: angular diameter (deg) of the key light: a sun whose shadows are soft in POV-Ray
SUN_SOFT = 3.0


#: the named views of :func:`view_camera`
VIEWS = ("jet", "all", "pool", "eye")
#: the eye view's camera height over the bank, as a share of the height of the falling water's
#: top (the water over the crest) above it: a person's eye, 1.6 m, by a weir 4.8 m high, this
#: scene's 0.6 m weir at a Froude scale of 1:8 (0.2 m); the lip of the weir is seen from below
EYE_HEIGHT = 1.0 / 3.0
#: the eye view stands this share of the fall (the falling water's top above the bank)
#: downstream of the pool's end (its sill), on the bank
EYE_BACK = 1.0
#: the eye view stands this share of the slab's depth to the +z side of the channel's middle
EYE_SIDE = 0.2


#: the jet view frames the fluid faster than this fraction of the JET_PERCENTILE-th percentile
#: of the fluid speed (a high percentile: the nappe may be a few per cent of the water)
JET_SPEED_FRACTION = 0.25
JET_PERCENTILE = 99.0


#: the pool view reaches this fraction of the pool's length above its walls (the nappe coming down)
POOL_VIEW_RISE = 0.5


def view_camera(view: str, data, bodies, ground_y, fluid_lo, fluid_hi, lo, hi, *,
                aspect: float = 4.0 / 3.0, pool: np.ndarray | None = None) -> Camera:
    """The camera of a named view (:data:`VIEWS`), from the default direction of
    :func:`default_camera`.

    ``jet``: the falling water from where it speeds up to where it lands: the
    box of the fluid moving faster than ``JET_SPEED_FRACTION`` (1/4) of the
    ``JET_PERCENTILE``-th (99th) percentile of the fluid speed (the nappe and
    the water accelerating over the crest, not the slow water of the tank), with the structure inside
    that box's x-range, down to the ground; the whole fluid when fewer than
    ten particles are that fast (water at rest). ``all``: the fluid, the
    structure and the ground. ``pool``: where the water lands: the box of the
    plunge pool's walls (``pool``, from :func:`pool_outline`), up to
    ``POOL_VIEW_RISE`` (0.5) of its length above them, where the nappe comes
    down into it; the ``all`` view when the scene has no pool. ``eye``
    (:func:`eye_camera`): a person on the bank at the plunge pool's end
    (its sill; without a pool, half the fall beyond the falling water),
    ``EYE_BACK`` (0.45) of the fall farther downstream, at eye height
    (:func:`eye_height`: ``EYE_HEIGHT``, a third of the falling water's top
    above the bank, 1.6 m by a 4.8 m weir) and ``EYE_SIDE`` (0.2) of the
    span off the channel's middle, looking up the channel at the falling
    water (the fast fluid's box from the bank up, across the span) with the
    field of view that just holds it (:func:`fit_camera`); its structure
    has side walls instead of the back wall (:mod:`mistviz.geometry.structure`).
    """
    if view not in VIEWS:
        raise UserError(f"Unknown view {view!r}; choose from {', '.join(VIEWS)}.")
    lo, hi = np.array(lo, float), np.array(hi, float)
    if ground_y is not None:
        lo[1] = min(lo[1], ground_y)
    if view == "jet":
        xy = _fast_fluid(data)
        if xy is not None:
            jlo, jhi = xy.min(axis=0) - data["d"], xy.max(axis=0) + data["d"]
            pts = [xy]
            for ext, _ in bodies:
                inx = (ext[:, 0] >= jlo[0]) & (ext[:, 0] <= jhi[0]) & (ext[:, 1] >= jlo[1] - 0.1 * (jhi[1] - jlo[1]))
                pts.append(ext[inx])
            xy = np.concatenate(pts)
            jlo, jhi = xy.min(axis=0) - data["d"], xy.max(axis=0) + data["d"]
            if ground_y is not None:
                jlo[1] = min(jlo[1], ground_y)
            lo = np.array([jlo[0], jlo[1], fluid_lo[2]])
            hi = np.array([jhi[0], jhi[1], fluid_hi[2]])
        else:
            lo = np.array([fluid_lo[0], min(fluid_lo[1], lo[1]), fluid_lo[2]])
            hi = np.array(fluid_hi)
    elif view == "eye":
        return eye_camera(data, bodies, ground_y, fluid_lo, fluid_hi, lo, aspect=aspect, pool=pool)
    elif view == "pool" and pool is not None and len(pool):
        plo, phi = pool.min(axis=0), pool.max(axis=0)
        top = phi[1] + POOL_VIEW_RISE * (phi[0] - plo[0])
        lo = np.array([plo[0] - data["d"], plo[1], fluid_lo[2]])
        hi = np.array([phi[0] + data["d"], top, fluid_hi[2]])
    return default_camera(lo, hi, aspect=aspect)


def _fast_fluid(data):
    """(M, 2) positions of the fluid faster than ``JET_SPEED_FRACTION`` of the
    ``JET_PERCENTILE``-th percentile of its speed (the falling water), or None when fewer than
    ten particles are."""
    fluid = data["kind"] == FLUID
    speed = np.hypot(*data["vel"][fluid].T) if fluid.any() else np.zeros(0)
    top = np.percentile(speed, JET_PERCENTILE) if len(speed) else 0.0
    fast = speed > JET_SPEED_FRACTION * top
    if np.count_nonzero(fast) < 10 or not top > 0:
        return None
    return data["pos"][fluid][fast]


def jet_box(data):
    """(lo, hi) 2D box of the fast fluid (:func:`_fast_fluid`, the falling water), or None."""
    xy = _fast_fluid(data)
    return None if xy is None else (xy.min(axis=0) - data["d"], xy.max(axis=0) + data["d"])


def fit_camera(position, lo, hi, *, aspect: float, margin: float = 1.1, min_angle: float = 20.0,
               max_angle: float = 75.0) -> Camera:
    """A camera at ``position`` looking at the middle of the box ``lo..hi`` (3-vectors) with the
    smallest vertical field of view (``min_angle`` to ``max_angle`` deg) that holds the box's corners
    at ``aspect``, times ``margin``."""
    P = np.asarray(position, float)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = 0.5 * (lo + hi)
    f = c - P
    f /= np.linalg.norm(f)
    r = np.cross(f, [0.0, 1.0, 0.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) - P
    ahead = np.maximum(corners @ f, 1e-6)
    tv = np.max(np.abs(corners @ u) / ahead)
    th = np.max(np.abs(corners @ r) / ahead) / aspect
    angle = 2.0 * np.degrees(np.arctan(margin * max(tv, th)))
    return Camera(position=tuple(float(v) for v in P), focal_point=tuple(float(v) for v in c),
                  view_up=(0.0, 1.0, 0.0), view_angle=float(np.clip(angle, min_angle, max_angle)))


def fall_top(data, pool: np.ndarray | None = None) -> float:
    """The falling water's top (m): the highest water within 2 d of the plunge pool's back (the
    weir's face, where the nappe leaves the crest), else the top of the fast fluid
    (:func:`jet_box`), else of all the fluid."""
    fluid = data["kind"] == FLUID
    pos, d = data["pos"][fluid], float(data["d"])
    if pool is not None and len(pool) and len(pos):
        x_face = float(np.min(pool[:, 0]))
        near = np.abs(pos[:, 0] - x_face) <= 2.0 * d
        if near.any():
            return float(pos[near, 1].max()) + 0.5 * d
    jb = jet_box(data)
    if jb is not None:
        return float(jb[1][1])
    return float(pos[:, 1].max()) if len(pos) else float(data["pos"][:, 1].max())


def eye_height(data, ground_y, pool: np.ndarray | None = None) -> tuple[float, float]:
    """The bank's level and the eye view's camera height (m) above it: :data:`EYE_HEIGHT` of the
    falling water's top (:func:`fall_top`) above the bank: the plunge pool's rim (its walls' top,
    the sill's crest), else the ground (``ground_y``)."""
    if pool is not None and len(pool):
        bank = float(np.max(pool[:, 1]))
    else:
        bank = float(ground_y) if ground_y is not None else float(data["pos"][:, 1].min())
    return bank, EYE_HEIGHT * max(fall_top(data, pool) - bank, float(data["d"]))


def eye_camera(data, bodies, ground_y, fluid_lo, fluid_hi, lo, *, aspect: float,
               pool: np.ndarray | None = None) -> Camera:
    """The ``eye`` view: from the bank at the plunge pool's end, at eye height, up the channel at the
    falling water (:func:`view_camera`)."""
    d = float(data["d"])
    bank, h_eye = eye_height(data, ground_y, pool)
    top = fall_top(data, pool)
    fall = max(top - bank, d)
    jb = jet_box(data)
    if jb is None:
        jlo, jhi = np.asarray(fluid_lo[:2], float), np.asarray(fluid_hi[:2], float)
    else:
        jlo, jhi = jb
    has_pool = pool is not None and len(pool)
    x_face = float(np.min(pool[:, 0])) if has_pool else float(jlo[0])
    x_end = float(np.max(pool[:, 0])) if has_pool else float(jhi[0]) + 0.5 * fall
    half = 0.5 * (float(fluid_hi[2]) - float(fluid_lo[2]))
    position = (x_end + EYE_BACK * fall, bank + h_eye, EYE_SIDE * 2.0 * half)
    # the fall: from the crest's lip down to the bank, from the face to where it lands
    box_lo = np.array([x_face - 3.0 * d, bank, -half])
    box_hi = np.array([max(min(float(jhi[0]), x_end - 0.1 * fall), x_face + 0.3 * fall), top + 3.0 * d, half])
    return fit_camera(position, box_lo, box_hi, aspect=aspect)


def load_camera(path) -> Camera:
    """A camera from a TOML file of numbers.

    Keys: ``position`` and ``focal_point`` ([x, y, z] in m, required),
    ``view_up`` ([x, y, z], default [0, 1, 0]) and ``view_angle`` (vertical
    field of view in degrees, 1 to 170, default 30). Anything else, a
    missing key or a bad value is a :class:`UserError` naming it.
    """
    import tomllib

    path = Path(path)
    if not path.is_file():
        raise UserError(f"Camera file '{path}' does not exist; check the path.")
    try:
        from sim.io import loads_toml

        raw = loads_toml(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"Camera file '{path}' is not valid TOML ({exc}); fix it.") from None
    keys = ("position", "focal_point", "view_up", "view_angle")
    unknown = [k for k in raw if k not in keys]
    if unknown:
        raise UserError(f"Camera file '{path}' has an unknown key '{unknown[0]}'; use {', '.join(keys)}.")

    def vec(name, default=None):
        if name not in raw:
            if default is None:
                raise UserError(f"Camera file '{path}' has no '{name}'; give it as [x, y, z] in metres.")
            return default
        v = raw[name]
        if (not isinstance(v, list) or len(v) != 3
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
                or not np.all(np.isfinite(v))):
            raise UserError(f"Camera file '{path}': '{name}' must be three finite numbers [x, y, z].")
        return tuple(float(x) for x in v)

    angle = raw.get("view_angle", 30.0)
    if not isinstance(angle, (int, float)) or isinstance(angle, bool) or not 1.0 <= float(angle) <= 170.0:
        raise UserError(f"Camera file '{path}': 'view_angle' must be a number of degrees from 1 to 170.")
    cam = Camera(position=vec("position"), focal_point=vec("focal_point"), view_up=vec("view_up", (0.0, 1.0, 0.0)),
                 view_angle=float(angle))
    from .backends.common import camera_frame

    try:
        camera_frame(cam)
    except UserError as exc:
        raise UserError(f"Camera file '{path}': {exc}") from None
    return cam
