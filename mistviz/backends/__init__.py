"""Renderers of a :class:`mistviz.scenegraph.Scene`, chosen by name and imported on first use.

``raster``  offscreen PyVista/VTK (OSMesa when installed): fast previews and
            animations; water is translucent, not refracting.
``povray``  a POV-Ray scene folder ray-traced by the ``povray`` program:
            refraction (ior 1.33), Fresnel reflection and scattering mist.
``mitsuba`` Mitsuba 3's volumetric path tracer, the physically based
            reference: multiple scattering in the mist, a dielectric water
            surface with total internal reflection, sky and sun light.

Importing this package loads neither OpenGL nor anything of POV-Ray; a raster
render never touches POV-Ray and a POV-Ray render never loads OpenGL.

The backend protocol
--------------------
Every backend module ``mistviz.backends.<name>`` offers

``unavailable_reason() -> str | None``
    None when the backend can render here, else one sentence naming what is
    missing and how to install it; cheap, and it loads neither OpenGL nor
    POV-Ray.
``available() -> bool``
    ``unavailable_reason() is None``.
``render(scene, out_png, *, width, height, quality, **options) -> Path``
    the PNG, written atomically.
``OPTIONS``
    the names of the ``options`` its ``render`` takes beyond the size and the
    quality (POV-Ray: ``timeout_s``, ``progress``, ``threads``); callers that
    hold options for every backend pass them through :func:`backend_options`.
``KEEPS_SCENE_FOLDER`` and ``scene_folder(out_png) -> Path``
    whether ``render`` leaves a folder of its own beside the image (POV-Ray:
    ``<stem>_pov/``, which renders again by itself) and where.

:func:`require` gives the module of a name or the one sentence of why it
cannot render; the command line asks these, never a backend's name.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

from sim.errors import UserError

BACKENDS = ("raster", "povray", "mitsuba")
PROTOCOL = ("available", "unavailable_reason", "render", "OPTIONS", "KEEPS_SCENE_FOLDER", "scene_folder")


def get_backend(name: str) -> ModuleType:
    """The backend module called ``name``; :class:`UserError` for an unknown name."""
    if name not in BACKENDS:
        raise UserError(f"Unknown backend '{name}'; choose one of {', '.join(BACKENDS)}.")
    return importlib.import_module(f"{__name__}.{name}")


def require(name: str) -> ModuleType:
    """The backend module called ``name``, checked to be able to render here.

    Raises :class:`UserError` with the backend's own sentence (what is missing,
    how to install it) before any scene is built.
    """
    mod = get_backend(name)
    reason = mod.unavailable_reason()
    if reason is not None:
        raise UserError(reason)
    return mod


def backend_options(mod: ModuleType, **options) -> dict:
    """The ``options`` that ``mod.render`` takes (its ``OPTIONS``), others left out."""
    return {k: v for k, v in options.items() if k in mod.OPTIONS}


def kept_scene_folder(mod: ModuleType, out_png: str | Path) -> Path | None:
    """The folder ``mod.render(scene, out_png)`` leaves beside the image, or None."""
    return mod.scene_folder(out_png) if mod.KEEPS_SCENE_FOLDER else None


def render(scene, out_png: str | Path, backend: str = "raster", *, width: int | None = None,
           height: int | None = None, quality: str = "draft", **options) -> Path:
    """Render ``scene`` into the PNG ``out_png`` with the backend named ``backend``.

    Parameters
    ----------
    scene : :class:`mistviz.scenegraph.Scene`
    out_png : output image; written to a temporary name and renamed, so a failed
        render leaves no half image (the POV-Ray backend also leaves its scene
        folder ``<stem>_pov/`` beside it).
    backend : "raster" or "povray".
    width, height : image size (pixels); None: :data:`mistviz.backends.common.DEFAULT_WIDTH` and
        ``DEFAULT_HEIGHT``.
    quality : "draft" or "final" (see each backend's presets).
    options : backend options (POV-Ray: ``timeout_s``, ``progress``, ``threads``).

    Returns
    -------
    Path of the image written.
    """
    from .common import RenderSettings, check_output

    mod = get_backend(backend)
    settings = RenderSettings(width, height, quality)
    check_output(out_png)
    return mod.render(scene, out_png, **settings.kw(), **options)
