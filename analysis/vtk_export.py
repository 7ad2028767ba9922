"""Rest states as VTK XML files that ParaView opens.

Per kept state ``TTTTTT``::

    beads_TTTTTT.vtu      one vertex per bead (meshio); point data: radius [m], id,
                          velocity [m/s], coordination [1], loaded [1] (1 for a bead
                          carrying the overburden), and any extra per-bead field
    contacts_TTTTTT.vtp   one line per contact (pyvista/VTK writer): pairs between bead
                          centres, then wall contacts from the bead centre to the contact
                          point; cell data: force_normal_magnitude [N], force_normal [N],
                          wall [1], and slid, created [1] when the contact analysis ran
    cell.vtp              the cell walls as a box surface
    beads.pvd, contacts.pvd   time series over the exported states (tap number as time)

In ParaView, show the beads with the *Point Gaussian* representation, scale array
``radius``, "Use Scale Array" on, scale factor 1: the spheres then have their true size.
Units are carried in the array names' documentation above and in ``units.json`` beside them,
since VTK arrays have no unit attribute.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
from taplab.workflow import store

#: SI unit of every array written, stored beside the files as ``units.json``.
UNITS: dict[str, str] = {
    "radius": "m",
    "id": "1",
    "velocity": "m/s",
    "coordination": "1",
    "loaded": "1",
    "displacement": "m",
    "force_normal_magnitude": "N",
    "force_normal": "N",
    "slid": "1",
    "created": "1",
    "wall": "1",
    "points": "m",
}


def write_beads_vtu(path: str | os.PathLike[str], position: np.ndarray, radius: np.ndarray,
                    point_data: Mapping[str, np.ndarray] | None = None) -> Path:
    """Write beads as VTK vertices in a ``.vtu`` file with meshio.

    Parameters
    ----------
    path
        Target file; written atomically.
    position
        (n, 3) bead centres in metres.
    radius
        (n,) bead radii in metres.
    point_data
        Extra per-bead arrays, (n,) or (n, 3).
    """
    import meshio

    pos = np.ascontiguousarray(position, dtype=float).reshape(-1, 3)
    data = {"radius": np.asarray(radius, dtype=float)}
    for name, arr in (point_data or {}).items():
        arr = np.asarray(arr)
        if len(arr) != len(pos):
            raise ValueError(f"bead array {name!r} has {len(arr)} rows for {len(pos)} beads")
        data[name] = arr.astype(float) if arr.dtype.kind == "b" else arr
    cells = [("vertex", np.arange(len(pos), dtype=np.int64).reshape(-1, 1))]
    mesh = meshio.Mesh(pos, cells, point_data=data)
    path = Path(path)
    with store.atomic_path(path) as tmp:
        meshio.write(tmp, mesh, file_format="vtu", binary=True, compression="zlib")
    return path


def write_contacts_vtp(path: str | os.PathLike[str], seg_i: np.ndarray, seg_j: np.ndarray,
                       cell_data: Mapping[str, np.ndarray] | None = None) -> Path:
    """Write contacts as line cells between bead centres in a ``.vtp`` file.

    Parameters
    ----------
    path
        Target file; written atomically.
    seg_i, seg_j
        (m, 3) contact end points in metres.
    cell_data
        Per-contact arrays, (m,) or (m, 3), e.g. the normal force.
    """
    import pyvista as pv

    p0 = np.asarray(seg_i, dtype=float).reshape(-1, 3)
    p1 = np.asarray(seg_j, dtype=float).reshape(-1, 3)
    m = len(p0)
    lines = np.column_stack([np.full(m, 2), np.arange(m), np.arange(m) + m]).reshape(-1)
    poly = pv.PolyData(np.concatenate([p0, p1]), lines=lines if m else None)
    for name, arr in (cell_data or {}).items():
        arr = np.asarray(arr)
        if len(arr) != m:
            raise ValueError(f"contact array {name!r} has {len(arr)} rows for {m} contacts")
        poly.cell_data[name] = arr.astype(np.uint8) if arr.dtype.kind == "b" else arr
    path = Path(path)
    with store.atomic_path(path) as tmp:
        # VTK picks the writer from the extension, which the temporary name lacks.
        from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

        writer = vtkXMLPolyDataWriter()
        writer.SetFileName(str(tmp))
        writer.SetInputData(poly)
        writer.SetDataModeToBinary()
        if not writer.Write():
            raise OSError(f"VTK could not write {path}")
    return path


def write_box_vtp(path: str | os.PathLike[str],
                  bounds: tuple[float, float, float, float, float, float]) -> Path:
    """Write the cell walls, ``(xmin, xmax, ymin, ymax, zmin, zmax)`` in metres, as a surface."""
    import pyvista as pv

    box = pv.Box(bounds=bounds)
    path = Path(path)
    with store.atomic_path(path) as tmp:
        from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

        writer = vtkXMLPolyDataWriter()
        writer.SetFileName(str(tmp))
        writer.SetInputData(box)
        if not writer.Write():
            raise OSError(f"VTK could not write {path}")
    return path


def write_pvd(path: str | os.PathLike[str], entries: Sequence[tuple[float, str]]) -> Path:
    """Write a ParaView collection: ``entries`` are (time, file name relative to the pvd)."""
    rows = "\n".join(
        f'    <DataSet timestep="{t:g}" group="" part="0" file={quoteattr(str(f))}/>'
        for t, f in entries
    )
    text = ('<?xml version="1.0"?>\n'
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
            "  <Collection>\n" + rows + "\n  </Collection>\n</VTKFile>\n")
    path = Path(path)
    store.write_text_atomic(path, text)
    return path


def write_units(directory: str | os.PathLike[str]) -> Path:
    """Write ``units.json`` (array name -> SI unit) into ``directory``."""
    path = Path(directory) / "units.json"
    store.write_json_atomic(path, UNITS)
    return path
