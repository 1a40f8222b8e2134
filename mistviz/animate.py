"""Movies of a run folder: one camera for every frame, frames kept so a movie resumes.

Camera and stage
----------------
:func:`animation_camera` chooses the one camera of a movie, first of

1. the camera given with the scene options (``camera=``): the user's;
2. the camera of a reference frame (``reference=N``): the one the still of
   frame ``N`` gets (:func:`mistviz.build.scene_for_run`);
3. the default camera (:func:`mistviz.camera.default_camera`) of the union of
   the frames' boxes (:func:`animation_box`), at the movie's aspect ratio.

The union box is read from the snapshots' arrays alone, without building a
scene: every fluid particle padded by ``2 d`` (a still pads its outline, which
reaches up to about ``d`` beyond the particle centres, by ``d``), every
isolated particle padded by the spread of its mist cloud at its age (the
largest distance of a mist particle from its cloud's centre in
``mist.npz``, or three standard deviations of the Gaussian fallback) plus
``d/2``, and the slab's ``-D/2 <= z <= D/2``. The ground, the backdrop
(:func:`mistviz.build.stage_background`) and the scene box are those of the
union as well (:func:`animation_stage`), so nothing of the stage moves: only
the water and the mist change from frame to frame. A particle's beads and
mist clouds are keyed by its id and its isolation age
(:mod:`mistviz.geometry.hashing`), so a cloud grows with its age and is
never drawn anew.

Frames folder
-------------
``MOVIE.mp4`` is assembled from the folder ``MOVIE_frames/`` beside it:

``frame_NNNNN.png``  the image of the run's frame ``NNNNN`` (its number in the
                     run folder, so ``--every`` only picks among them), each
                     written to a temporary name and renamed;
``manifest.json``    ``{"format": 1, "options": {...}, "frames": {"NNNNN":
                     digest}}``: the options every image depends on (backend,
                     size, quality, the scene options with a digest of the
                     mist file, the camera, the stage) and, for each image
                     finished, a digest (BLAKE2b) of the snapshot it shows.

A rerun renders only the frames whose image is missing, is not listed in the
manifest (the run stopped between the image and the manifest) or shows a
snapshot that has changed since; the others are kept. A rerun with other
options is refused with a :class:`sim.errors.UserError` naming the options
that differ: the images there may have cost hours of ray tracing, so they are
never thrown away unasked (delete the folder or choose another output). The
movie is encoded at the end (H.264, ``imageio-ffmpeg``) to a temporary name
and renamed. A POV-Ray frame's scene folder is removed once its image is
written (the manifest and the run folder make it again).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim.errors import UserError

from .backends.common import DEFAULT_HEIGHT, DEFAULT_WIDTH
from .scenegraph import Background, Camera, Scene

MANIFEST = "manifest.json"
MANIFEST_FORMAT = 1
FALLBACK_SIGMAS = 3.0     # spread of a Gaussian fallback cloud, in standard deviations
OUTLINE_PAD = 2.0         # fluid padding (d): a still's d beyond the outline, which
                          # reaches up to about d beyond the particle centres


@dataclass(frozen=True)
class Stage:
    """What stays fixed over a movie: the camera, the ground and backdrop, the box."""

    camera: Camera
    background: Background
    bounds: tuple[float, float, float, float, float, float]


# ---------------------------------------------------------------- frames and box

def run_frames(run_dir) -> list[Path]:
    """The snapshot files of a run folder; :class:`UserError` when there are none."""
    from sim.io import RunFolder

    return RunFolder(run_dir).require_frames()


def _frame_list(run_dir, frames) -> list[int]:
    from sim.io import RunFolder

    if frames is not None and not len(frames):
        raise UserError("The movie has no frames; choose at least one frame.")
    return RunFolder(run_dir).indices(None if frames is None else [int(i) for i in frames], negative=False)


def frame_times(run_dir) -> np.ndarray:
    """Simulated time (s) of every frame of a run folder (:func:`sim.io.frame_times`)."""
    from sim.io import frame_times as times

    return np.array(times(run_frames(run_dir), check=False), dtype=np.float64)


def _mist_source(run_dir, scene_kw: dict):
    """The mist option a still of ``run_dir`` would use (``RUN_DIR/mist.npz`` by default)."""
    if "mist" in scene_kw:
        m = scene_kw["mist"]
        return Path(m) if isinstance(m, str) else m
    m = Path(run_dir) / "mist.npz"
    return m if m.is_file() else None


def mist_spread(mist) -> tuple[np.ndarray, np.ndarray]:
    """Stored ages (s) and the largest in-plane distance (m) of a mist particle
    from its cloud's centre at each age, over the front and back clouds."""
    from .geometry.mist import load_mist

    md = load_mist(mist)
    r = np.zeros(len(md["ages"]))
    for side in ("front", "back"):
        S = md[side]                                             # (K, N, 3), jet frame
        ok = np.isfinite(S).all(axis=-1)
        cnt = np.maximum(ok.sum(axis=1), 1)[:, None]
        c = np.where(ok[..., None], S, 0.0).sum(axis=1) / cnt    # (K, 3)
        dist = np.linalg.norm((S - c[:, None, :])[..., :2], axis=-1)
        r = np.maximum(r, np.where(ok, dist, 0.0).max(axis=1, initial=0.0))
    return md["ages"], r


def animation_box(run_dir, frames=None, *, depth_factor: float = 40.0, mist=None,
                  **_scene_kw) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The union of the frames' boxes, from their snapshots' arrays (module docstring).

    Returns
    -------
    lo, hi : (3,) corners (m).  ground_y : the lowest particle less ``d`` (m).
    d : the particle diameter (m).
    """
    from sim.io import read_snapshot
    from sim.state import FLUID, ISOLATED

    from .geometry.mist import FALLBACK_DIFFUSIVITY

    files = run_frames(run_dir)
    frames = _frame_list(run_dir, frames)
    spread = mist_spread(mist) if mist is not None else None
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    ground, d = np.inf, None
    for i in frames:
        snap = read_snapshot(files[i])
        d = float(snap["d"]) if d is None else d
        pos, kind = snap["pos"], snap["kind"]
        fluid = kind == FLUID
        p = pos[fluid] if fluid.any() else pos
        lo = np.minimum(lo, p.min(axis=0) - OUTLINE_PAD * d)
        hi = np.maximum(hi, p.max(axis=0) + OUTLINE_PAD * d)
        ground = min(ground, float(pos[:, 1].min()) - d)
        iso = fluid & (snap["label"] == ISOLATED)
        if iso.any():
            age = np.maximum(np.nan_to_num(snap["iso_age"][iso], nan=0.0), 0.0)
            if spread is None:
                r = FALLBACK_SIGMAS * np.sqrt(2.0 * FALLBACK_DIFFUSIVITY * age)
            else:
                r = np.interp(age, *spread)
            r = (r + 0.5 * d)[:, None]
            lo = np.minimum(lo, (pos[iso] - r).min(axis=0))
            hi = np.maximum(hi, (pos[iso] + r).max(axis=0))
    half = 0.5 * depth_factor * d
    return np.r_[lo, -half], np.r_[hi, half], ground, d


def animation_camera(run_dir, frames=None, *, aspect: float = 16 / 9, reference=None,
                     box=None, **scene_kw) -> Camera:
    """The one camera of a movie of ``frames`` (module docstring, in that order).

    Parameters
    ----------
    run_dir : the run folder.  frames : frame numbers (None: all).
    aspect : width / height of the movie.
    reference : a frame number whose still's camera every frame takes, or None.
    box : :func:`animation_box` output, when already computed.
    scene_kw : the scene options (:func:`mistviz.build.build_scene`); a
        ``camera`` among them is the user's and wins.
    """
    from .build import scene_for_run
    from .camera import default_camera

    if scene_kw.get("camera") is not None:
        return scene_kw["camera"]
    if reference is not None:
        kw = {k: v for k, v in scene_kw.items() if k != "camera"}
        return scene_for_run(run_dir, frame=reference, **kw).camera
    if box is None:
        box = animation_box(run_dir, frames, **{**scene_kw, "mist": _mist_source(run_dir, scene_kw)})
    lo, hi = box[0], box[1]
    return default_camera(lo, hi, aspect=aspect)


def animation_stage(run_dir, frames=None, *, aspect: float = 16 / 9, reference=None,
                    **scene_kw) -> Stage:
    """Camera, background and box of a movie of ``frames``.

    The camera is :func:`animation_camera`'s; the background (sky, the ground
    at the walls' ground level, or the checker) is that of the reference frame
    (default: the movie's last) seen by that camera, and the box is the union
    of the frames' boxes and the reference scene's (the structure included).
    """
    import warnings

    from .build import scene_for_run

    kw = dict(scene_kw)
    kw["mist"] = _mist_source(run_dir, kw)
    box = animation_box(run_dir, frames, **kw)
    lo, hi, ground, d = box
    ref = reference if reference is not None else _frame_list(run_dir, frames)[-1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if reference is not None and kw.get("camera") is None:
            ref_scene = scene_for_run(run_dir, frame=ref, **{**kw, "aspect": aspect})  # its camera is the movie's
            cam = ref_scene.camera
        else:
            cam = animation_camera(run_dir, frames, aspect=aspect, reference=reference, box=box, **kw)
            ref_scene = scene_for_run(run_dir, frame=ref, **{**kw, "camera": cam})
    rb = np.asarray(ref_scene.bounds, float)
    lo, hi = np.minimum(lo, rb[0::2]), np.maximum(hi, rb[1::2])
    return Stage(camera=cam, background=ref_scene.background,
                 bounds=tuple(float(v) for v in np.ravel([lo, hi], "F")))


def frame_scene(run_dir, frame: int, stage: Stage, **scene_kw) -> Scene:
    """The scene of one frame on the movie's stage (its camera, ground, backdrop, box)."""
    from .build import scene_for_run

    kw = {**scene_kw, "camera": stage.camera}
    scene = scene_for_run(run_dir, frame=frame, **kw)
    return dataclasses.replace(scene, background=stage.background, bounds=stage.bounds)


# ---------------------------------------------------------------- frames folder

def frames_folder(out_mp4) -> Path:
    """``MOVIE.mp4`` -> ``MOVIE_frames/``."""
    out = Path(out_mp4)
    return out.with_name(out.stem + "_frames")


def frame_png(folder, frame: int) -> Path:
    return Path(folder) / f"frame_{int(frame):05d}.png"


def file_digest(path) -> str:
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _jsonable(v: Any) -> Any:
    if isinstance(v, Path):
        return {"file": v.name, "blake2b": file_digest(v)}
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {type(v).__name__: _jsonable(dataclasses.asdict(v))}
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in sorted(v.items())}
    if isinstance(v, (tuple, list)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    raise UserError(f"The scene option {v!r} cannot be recorded in the frames manifest; "
                    f"give it as numbers, names or a file path.")


def frame_options(stage: Stage, *, backend: str, width: int, height: int, quality: str,
                  scene_kw: dict) -> dict:
    """What the images of a movie depend on, as stored in its manifest."""
    scene = {k: v for k, v in scene_kw.items() if k != "camera"}
    opts = {"backend": backend, "width": int(width), "height": int(height), "quality": quality,
            "scene": _jsonable(scene), "camera": _jsonable(dataclasses.asdict(stage.camera)),
            "background": _jsonable(dataclasses.asdict(stage.background)),
            "bounds": _jsonable(stage.bounds)}
    return json.loads(json.dumps(opts))


def _read_manifest(folder: Path) -> dict | None:
    p = folder / MANIFEST
    if not p.is_file():
        return None
    try:
        m = json.loads(p.read_text())
        assert m["format"] == MANIFEST_FORMAT and isinstance(m["options"], dict)
        assert isinstance(m["frames"], dict)
        return m
    except Exception:  # noqa: BLE001 - any unreadable manifest is refused alike
        raise UserError(f"'{p}' is not a frames manifest of this toolkit; delete the folder "
                        f"'{folder}' or choose another output.") from None


def _write_manifest(folder: Path, manifest: dict) -> None:
    from sim.io import write_text_atomic

    write_text_atomic(folder / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True) + "\n")


def open_frames_folder(folder, options: dict) -> dict:
    """Create ``folder`` with a fresh manifest, or check that its manifest holds
    the same ``options``; returns the manifest. Refuses other options."""
    from sim.io import output_folder

    folder = output_folder(folder, "frames folder", parents=False)
    old = _read_manifest(folder)
    if old is None:
        if any(folder.glob("frame_*.png")):
            raise UserError(f"The folder '{folder}' holds frames without a manifest; delete it or "
                            f"choose another output.")
        manifest = {"format": MANIFEST_FORMAT, "options": options, "frames": {}}
        _write_manifest(folder, manifest)
        return manifest
    if old["options"] != options:
        keys = sorted(set(old["options"]) | set(options))
        diff = [k for k in keys if old["options"].get(k) != options.get(k)]
        raise UserError(f"The frames in '{folder}' were rendered with other options "
                        f"(differing: {', '.join(diff)}); delete that folder to render them "
                        f"again, or choose another output.")
    return old


def render_frames(run_dir, frames, folder, stage: Stage, *, backend: str = "raster",
                  width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT, quality: str = "draft",
                  options: dict | None = None, progress: bool = False,
                  scene_kw: dict | None = None, client=None) -> tuple[int, int]:
    """Render the frames missing from ``folder``; returns ``(rendered, kept)``.

    With a Dask ``client`` (:func:`sim.distributed.client`), one task per
    frame; the manifest is kept by this process as the frames come in.
    """
    from .backends import backend_options, require

    mod = require(backend)
    scene_kw = dict(scene_kw or {})
    folder = Path(folder)
    files = run_frames(run_dir)
    manifest = open_frames_folder(folder, frame_options(stage, backend=backend, width=width,
                                                        height=height, quality=quality,
                                                        scene_kw=scene_kw))
    opts = backend_options(mod, **(options or {}))
    from tqdm import tqdm

    todo, kept = [], 0
    for i in frames:
        digest = file_digest(files[i])
        if frame_png(folder, i).is_file() and manifest["frames"].get(f"{i:05d}") == digest:
            kept += 1
        else:
            todo.append((i, digest))
    job = dict(run_dir=str(run_dir), folder=str(folder), stage=stage, backend=backend, width=width,
               height=height, quality=quality, opts=opts, scene_kw=scene_kw)
    with tqdm(total=len(todo), desc="frames", unit="frame", disable=not progress) as bar:
        if client is None:
            done = (render_frame(i, digest, **job) for i, digest in todo)
        else:                       # one task a frame; each worker builds its scene from the run folder
            from dask.distributed import as_completed

            futures = [client.submit(render_frame, i, digest, **job, key=f"frame-{i:05d}-{digest[:12]}",
                                     pure=False) for i, digest in todo]
            done = (f.result() for f in as_completed(futures))
        for i, digest in done:
            manifest["frames"][f"{i:05d}"] = digest
            _write_manifest(folder, manifest)
            bar.update(1)
    from sim.io import clean_temporaries

    clean_temporaries(folder)       # every task is done: what is left was written by a killed worker
    return len(todo), kept


def render_frame(i: int, digest: str, *, run_dir: str, folder: str, stage: Stage, backend: str,
                 width: int, height: int, quality: str, opts: dict, scene_kw: dict) -> tuple[int, str]:
    """Render frame ``i`` of a movie into its frames folder (atomically, under its final
    name); the task of one frame, serial or on a Dask worker. Returns ``(i, digest)``."""
    import warnings

    from .backends import kept_scene_folder, require

    mod = require(backend)
    png = frame_png(folder, i)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = frame_scene(run_dir, i, stage, **scene_kw)
    mod.render(scene, png, width=width, height=height, quality=quality, **opts)
    extra = kept_scene_folder(mod, png)
    if extra is not None and extra.is_dir():
        shutil.rmtree(extra)
    return i, digest


#: the frame rates a movie may have (fps): H.264 in MP4 takes rates from a frame in 10 s (ffmpeg
#: wrote a 0-byte movie at 1e-9 and failed on inf) to more than any display shows
FPS_RANGE = (0.1, 240.0)


def assemble(folder, frames, out_mp4, *, fps: float = 25.0) -> Path:
    """Encode the images of ``frames`` in ``folder`` as an H.264 movie (written atomically)."""
    import warnings

    import imageio.v2 as imageio

    from sim.io import atomic_path

    from .backends.common import read_png

    out = Path(out_mp4)
    for stale in Path(out).parent.glob(f".{Path(out).stem}.*.tmp.mp4"):    # left by a killed assembly
        stale.unlink(missing_ok=True)
    with atomic_path(out, suffix=".mp4") as tmp, warnings.catch_warnings():
        warnings.simplefilter("once")
        writer = imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264",
                                    pixelformat="yuv420p", macro_block_size=2,
                                    ffmpeg_log_level="error")
        try:
            for i in frames:
                writer.append_data(np.ascontiguousarray(read_png(frame_png(folder, i))))
        finally:
            writer.close()
    return out


def animate(run_dir, out_mp4, *, frames=None, backend: str = "raster", width: int = DEFAULT_WIDTH,
            height: int = DEFAULT_HEIGHT, quality: str = "draft", fps: float = 25.0, reference=None,
            options: dict | None = None, progress: bool = False, client=None, **scene_kw) -> dict:
    """A movie of ``frames`` of a run folder on one stage, resuming from its frames folder.

    Parameters
    ----------
    run_dir : the run folder.  out_mp4 : the movie (``.mp4``).
    frames : frame numbers in movie order (None: every frame).
    backend, width, height, quality : as for a still (:func:`mistviz.backends.render`).
    fps : frames per second of the movie.
    reference : a frame whose still's camera the movie takes (None: the union's).
    options : backend options (those its ``OPTIONS`` names are passed on).
    progress : a progress bar over the frames.
    client : a Dask client to render the frames on (None: here, one by one).
    scene_kw : scene options (:func:`mistviz.build.build_scene`); ``camera``
        there is used for every frame.

    Returns
    -------
    dict with ``out``, ``folder``, ``frames`` (count), ``rendered``, ``kept``,
    ``camera`` and ``wall_s``.
    """
    from .backends import require
    from .backends.common import RenderSettings, check_output

    t0 = time.perf_counter()
    out = check_output(out_mp4, suffixes=(".mp4",))
    s = RenderSettings(width, height, quality)
    width, height = s.width, s.height
    if width % 2 or height % 2:
        raise UserError(f"A movie needs an even width and height, not {width}x{height}; "
                        f"change --width/--height.")
    if not (isinstance(fps, (int, float)) and FPS_RANGE[0] <= fps <= FPS_RANGE[1]):
        raise UserError(f"A movie's frame rate must be between {FPS_RANGE[0]:g} and {FPS_RANGE[1]:g} frames "
                        f"per second, not {fps!r}; change --fps.")
    require(backend)
    frames = _frame_list(run_dir, frames)
    scene_kw = dict(scene_kw)
    scene_kw["mist"] = _mist_source(run_dir, scene_kw)
    stage = animation_stage(run_dir, frames, aspect=width / height, reference=reference, **scene_kw)
    folder = frames_folder(out)
    rendered, kept = render_frames(run_dir, frames, folder, stage, backend=backend, width=width,
                                   height=height, quality=quality, options=options,
                                   progress=progress, scene_kw=scene_kw, client=client)
    assemble(folder, frames, out, fps=fps)
    return {"out": out, "folder": folder, "frames": len(frames), "rendered": rendered,
            "kept": kept, "camera": stage.camera, "wall_s": time.perf_counter() - t0}
