"""ParaView output of an inflation: one ``.vtu`` per converged step and a ``.pvd``
collection (meshio's XDMF time series is avoided: it writes its ``.h5`` relative to
the working directory, meshio issue 1442).

The linear tetrahedra of the mesh are written with the vertex displacement as point
data (use ParaView's "Warp By Vector"), and the material index and any per-step fields
(`inflate` writes J and the Gent lock fraction) as cell data.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from actuator_fe.atomic import atomic_output, write_text_atomic

__all__ = ["VtuSeries"]


class VtuSeries:
    """Writer of a ParaView time series under ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
        Folder for ``<stem>_NNNN.vtu`` and ``<stem>.pvd`` (created if missing).
    mesh : skfem.MeshTet
        The reference mesh [m].
    material_index : ndarray of int, shape (n_elements,)
        Material region of each element (cell data ``material``).
    stem : str
        File name stem.
    """

    def __init__(self, out_dir, mesh, material_index, stem: str = "inflation"):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.points = np.ascontiguousarray(mesh.p.T)
        self.cells = np.ascontiguousarray(mesh.t.T)
        self.material = np.asarray(material_index, dtype=np.int32)
        self.stem = stem
        self.entries: list[tuple[float, str]] = []

    def write(self, time_value: float, displacement: np.ndarray, point_data: dict | None = None,
              cell_data: dict | None = None) -> Path:
        """Write one step.

        Parameters
        ----------
        time_value : float
            The step's abscissa in the collection (the normalised volume change).
        displacement : ndarray, shape (n_vertices, 3)
            Vertex displacements [m].
        point_data : dict, optional
            Extra vertex fields.
        cell_data : dict, optional
            Per-element fields, each of shape (n_elements,), beside ``material``.
        """
        import meshio

        name = f"{self.stem}_{len(self.entries):04d}.vtu"
        data = {"displacement": np.asarray(displacement, dtype=float)}
        data.update(point_data or {})
        fields = {"material": [self.material]}
        fields.update({k: [np.asarray(v, dtype=float)] for k, v in (cell_data or {}).items()})
        with atomic_output(self.dir / name) as tmp:  # never a half-written step
            meshio.write(tmp, meshio.Mesh(self.points, [("tetra", self.cells)], point_data=data,
                                          cell_data=fields), file_format="vtu")
        self.entries.append((float(time_value), name))
        self._write_pvd()
        return self.dir / name

    def _write_pvd(self) -> None:
        lines = ['<?xml version="1.0"?>',
                 '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">', "  <Collection>"]
        for t, name in self.entries:
            lines.append(f'    <DataSet timestep="{t:.9g}" group="" part="0" file={quoteattr(name)}/>')
        lines += ["  </Collection>", "</VTKFile>", ""]
        write_text_atomic(self.dir / f"{self.stem}.pvd", "\n".join(lines))
