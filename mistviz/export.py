"""Write a scene's geometry to files other tools read (ParaView, Blender, ...).

``export_scene(scene, folder)`` writes, each atomically (temporary name, then
rename; :func:`sim.io.atomic_path`):

* every mesh layer as ``<name>.vtp`` (with point normals ``Normals``) and
  ``<name>.ply``;
* every sphere layer as ``<name>.vtp`` points with a ``radius`` point array;
* every volume layer as ``<name>.vti`` (``pyvista.ImageData``, point array
  ``density`` in droplets per m^3) and its splat points as
  ``<name>_points.vtp`` with the point array ``weight``.

Only ``pyvista``'s data objects are used (no plotting, no OpenGL).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.errors import UserError
from sim.io import atomic_path


def _polydata(points, faces=None):
    import pyvista as pv

    if faces is None:
        return pv.PolyData(np.asarray(points, dtype=np.float64))
    f = np.column_stack([np.full(len(faces), 3), faces]).astype(np.int64).ravel()
    return pv.PolyData(np.asarray(points, dtype=np.float64), f)


def export_scene(scene, folder) -> list[Path]:
    """Write the scene's meshes, spheres and volumes into ``folder``.

    Returns
    -------
    The paths written, in the order meshes (vtp, ply), spheres, volumes.
    """
    import pyvista as pv

    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"Cannot create the export folder '{folder}' ({exc.strerror}); choose another.") from None
    out: list[Path] = []

    def save(obj, path: Path):
        with atomic_path(path) as tmp:
            obj.save(str(tmp))
        out.append(path)

    for m in scene.meshes:
        pd = _polydata(m.points, m.faces)
        if m.normals is not None:
            pd.point_data["Normals"] = np.asarray(m.normals, dtype=np.float64)
        save(pd, folder / f"{m.name}.vtp")
        save(_polydata(m.points, m.faces), folder / f"{m.name}.ply")
    for s in scene.spheres:
        pd = _polydata(s.centers)
        pd.point_data["radius"] = np.full(len(s.centers), float(s.radius))
        save(pd, folder / f"{s.name}.vtp")
    for v in scene.volumes:
        img = pv.ImageData(dimensions=v.shape, spacing=v.spacing, origin=v.origin)
        img.point_data["density"] = np.asarray(v.density, dtype=np.float32).ravel(order="F")
        save(img, folder / f"{v.name}.vti")
        if v.points is not None and len(v.points):
            pd = _polydata(v.points)
            pd.point_data["weight"] = np.asarray(v.weights, dtype=np.float64)
            save(pd, folder / f"{v.name}_points.vtp")
    return out
