"""Write a scene's geometry to files other tools read (ParaView, Blender, ...).

``export_scene(scene, folder)`` writes, each atomically (temporary name, then
rename; :func:`sim.io.atomic_path`):

* every mesh layer as ``<name>.vtp`` (with point normals ``Normals``),
  ``<name>.ply`` and ``<name>.obj`` (Wavefront, with its vertex normals bound
  to the faces, ``f a//a b//b c//c``: Blender's and Houdini's importers, and
  Blender's mesh-sequence add-ons, read a folder of them as an animation);
* every sphere layer as ``<name>.vtp`` points with a ``radius`` point array,
  as ``<name>.ply``, a mesh of one icosphere (80 faces) per sphere, for
  tools that take meshes only, and as ``<name>_points.ply``, a point cloud
  with a per-point ``radius`` (for instancing spheres in Blender's geometry
  nodes or Houdini's copy-to-points);
* every volume layer as ``<name>.vti`` (``pyvista.ImageData``, point array
  ``density`` in droplets per m^3) and its splat points as
  ``<name>_points.vtp`` and ``<name>_points.ply`` with the point array
  ``weight`` (real droplets per point).

The volumes have no OpenVDB file: no maintained OpenVDB wheel exists on the
package index (``pyopenvdb`` was last released in 2020, for Python 3.8).
The next best for Blender and Houdini is the splat point cloud above, which
both turn into a volume (geometry nodes' Points to Volume; Houdini's Volume
Rasterize Attributes), and the ``.vti`` for ParaView.

``export_run(run_dir, out)`` does that for every frame of a run, into
``out/frame_NNNNN/``, and writes one ParaView series per file name
(``out/<name>.pvd``, with the frames' times) beside them.

Only ``pyvista``'s data objects are used (no plotting, no OpenGL).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.io import atomic_path


def _polydata(points, faces=None):
    import pyvista as pv

    if faces is None:
        return pv.PolyData(np.asarray(points, dtype=np.float64))
    f = np.column_stack([np.full(len(faces), 3), faces]).astype(np.int64).ravel()
    return pv.PolyData(np.asarray(points, dtype=np.float64), f)


def _save_points_ply(points, path: Path, **values) -> None:
    """Points with per-point values (``weight=...``, ``radius=...``) as a vertex-only PLY (meshio)."""
    import meshio

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    m = meshio.Mesh(pts, [("vertex", np.arange(len(pts))[:, None])],
                    point_data={k: np.broadcast_to(np.asarray(v, dtype=np.float64), (len(pts),)).copy()
                                for k, v in values.items()})
    with atomic_path(path) as tmp:
        meshio.write(tmp, m, file_format="ply")


def _save_obj(points, faces, normals, path: Path) -> None:
    """A triangle mesh as Wavefront OBJ, its normals bound to the faces (``f a//a ...``),
    written with numpy (meshio's writer leaves the normals unbound and loops in Python)."""
    import io

    pts = np.asarray(points, dtype=np.float64)
    tri = np.asarray(faces, dtype=np.int64) + 1
    buf = io.StringIO()
    np.savetxt(buf, pts, fmt="v %.7g %.7g %.7g")
    if normals is not None:
        np.savetxt(buf, np.asarray(normals, dtype=np.float64), fmt="vn %.6g %.6g %.6g")
        np.savetxt(buf, np.repeat(tri, 2, axis=1), fmt="f %d//%d %d//%d %d//%d")
    else:
        np.savetxt(buf, tri, fmt="f %d %d %d")
    with atomic_path(path) as tmp:
        Path(tmp).write_text(buf.getvalue(), encoding="ascii")


def export_scene(scene, folder) -> list[Path]:
    """Write the scene's meshes, spheres and volumes into ``folder``.

    Returns
    -------
    The paths written, in the order meshes (vtp, ply), spheres, volumes.
    """
    import pyvista as pv

    from sim.io import output_folder

    folder = output_folder(folder, "export folder")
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
        _save_obj(m.points, m.faces, m.normals, folder / f"{m.name}.obj")
        out.append(folder / f"{m.name}.obj")
    for s in scene.spheres:
        pd = _polydata(s.centers)
        pd.point_data["radius"] = np.full(len(s.centers), float(s.radius))
        save(pd, folder / f"{s.name}.vtp")
        ball = pv.Icosphere(radius=float(s.radius), nsub=1)
        base_f = ball.faces.reshape(-1, 4)[:, 1:]
        c = np.asarray(s.centers, dtype=np.float64)
        pts = (ball.points[None, :, :] + c[:, None, :]).reshape(-1, 3)
        faces = (base_f[None, :, :] + (np.arange(len(c)) * ball.n_points)[:, None, None]).reshape(-1, 3)
        save(_polydata(pts, faces), folder / f"{s.name}.ply")
        _save_points_ply(s.centers, folder / f"{s.name}_points.ply", radius=float(s.radius))
        out.append(folder / f"{s.name}_points.ply")
    for v in scene.volumes:
        img = pv.ImageData(dimensions=v.shape, spacing=v.spacing, origin=v.origin)
        img.point_data["density"] = np.asarray(v.density, dtype=np.float32).ravel(order="F")
        save(img, folder / f"{v.name}.vti")
        if v.points is not None and len(v.points):
            pd = _polydata(v.points)
            pd.point_data["weight"] = np.asarray(v.weights, dtype=np.float64)
            save(pd, folder / f"{v.name}_points.vtp")
            _save_points_ply(v.points, folder / f"{v.name}_points.ply", weight=v.weights)
            out.append(folder / f"{v.name}_points.ply")
    return out


def export_run(run_dir, out, frames=None, *, progress: bool = False, **scene_kw) -> dict[str, Path]:
    """Export every frame of a run (or ``frames``, numbers) into ``out`` (module docstring).

    Returns the ParaView series written, by name (``{"surface": out/surface.pvd, ...}``; the
    default look's water is ``surface.ply`` / ``surface.vtp``, the paper look's ``slab.*``).
    """
    from sim.io import RunFolder, output_folder, write_pvd

    from .build import scene_for_run

    out = Path(out)
    frames = RunFolder(run_dir).indices(None if frames is None else [int(i) for i in frames])   # -1: the last
    out = output_folder(out, "export folder")       # checked before any frame is built
    for i in frames:
        f = out / f"frame_{i:05d}"
        if f.is_symlink():
            output_folder(f, "export's frame folder")
    series: dict[str, list[tuple[float, str]]] = {}
    it = frames
    if progress:
        from tqdm import tqdm

        it = tqdm(frames, desc="export", unit="frame")
    for i in it:
        scene = scene_for_run(run_dir, frame=i, **scene_kw)
        for p in export_scene(scene, out / f"frame_{i:05d}"):
            if p.suffix in (".vtp", ".vti"):
                series.setdefault(p.stem, []).append((scene.t, f"{p.parent.name}/{p.name}"))
    written = {}
    for name, entries in series.items():
        write_pvd(out / f"{name}.pvd", entries)
        written[name] = out / f"{name}.pvd"
    return written
