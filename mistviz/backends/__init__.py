"""Renderers of a :class:`mistviz.scene.Scene`, chosen by name and imported on first use.

``raster``  offscreen PyVista/VTK (OSMesa when installed): fast previews and
            animations; water is translucent, not refracting.
``povray``  a POV-Ray scene folder ray-traced by the ``povray`` program:
            refraction (ior 1.33), Fresnel reflection and scattering mist.

Importing this package loads neither OpenGL nor anything of POV-Ray; a raster
render never touches POV-Ray and a POV-Ray render never loads OpenGL.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

from sim.errors import UserError

BACKENDS = ("raster", "povray")


def get_backend(name: str) -> ModuleType:
    """The backend module called ``name``; :class:`UserError` for an unknown name."""
    if name not in BACKENDS:
        raise UserError(f"Unknown backend '{name}'; choose one of {', '.join(BACKENDS)}.")
    return importlib.import_module(f"{__name__}.{name}")


def render(scene, out_png: str | Path, backend: str = "raster", *, width: int = 1280,
           height: int = 720, quality: str = "draft", **options) -> Path:
    """Render ``scene`` into the PNG ``out_png`` with the backend named ``backend``.

    Parameters
    ----------
    scene : :class:`mistviz.scene.Scene`
    out_png : output image; written to a temporary name and renamed, so a failed
        render leaves no half image (the POV-Ray backend also leaves its scene
        folder ``<stem>_pov/`` beside it).
    backend : "raster" or "povray".
    width, height : image size (pixels).
    quality : "draft" or "final" (see each backend's presets).
    options : backend options (POV-Ray: ``timeout_s``, ``progress``, ``threads``).

    Returns
    -------
    Path of the image written.
    """
    from .common import check_output, check_quality

    mod = get_backend(backend)
    check_quality(quality)
    check_output(out_png)
    return mod.render(scene, out_png, width=width, height=height, quality=quality, **options)
