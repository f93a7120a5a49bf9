"""Conversions between trimesh meshes and manifold3d solids.

manifold3d does the booleans (exact topology, guaranteed manifold output); trimesh is the
interchange type the rest of the pipeline reads. Conversions use the 64-bit mesh type so that
metre-scale coordinates keep sub-micrometre precision through repeated cuts.
"""

from __future__ import annotations

import manifold3d
import numpy as np
import trimesh


def to_manifold(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    """Build a manifold solid from a closed trimesh mesh; raise if manifold3d rejects it."""
    return to_manifold_arrays(mesh.vertices, mesh.faces)


def to_manifold_arrays(vertices: np.ndarray, faces: np.ndarray) -> manifold3d.Manifold:
    """Build a manifold solid from vertex/face arrays; raise if manifold3d rejects them."""
    m = manifold3d.Mesh64(
        vert_properties=np.array(vertices, dtype=np.float64, order="C"),  # plain ndarray, not TrackedArray
        tri_verts=np.array(faces, dtype=np.uint64, order="C"),
    )
    solid = manifold3d.Manifold(m)
    if solid.status() != manifold3d.Error.NoError:
        raise ValueError(f"mesh is not a closed oriented 2-manifold ({solid.status()})")
    return solid


def to_trimesh(solid: manifold3d.Manifold) -> trimesh.Trimesh:
    """Convert a manifold solid to trimesh without reordering faces (labels index faces)."""
    m = solid.to_mesh64()
    vertices = np.asarray(m.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(m.tri_verts, dtype=np.int64).reshape(-1, 3)
    # process=False: keep manifold's face order so per-face labels stay aligned.
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def to_trimesh_with_origin(solid: manifold3d.Manifold) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Convert and also return, per face, the originalID of the mesh that face came from.

    manifold3d keeps, through every boolean, which input solid each output triangle was
    taken from (triangle "runs" tagged with an originalID). That is how fracture tells intact
    surface from cut surface without any distance tolerance.
    """
    vertices, faces, origin = mesh_arrays_with_origin(solid)
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False), origin


def mesh_arrays_with_origin(solid: manifold3d.Manifold) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``to_trimesh_with_origin`` as plain arrays: vertices (float64), faces (int64), and the
    originalID per face (-1 where no run covers it), without building a Trimesh."""
    m = solid.to_mesh64()
    vertices = np.asarray(m.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(m.tri_verts, dtype=np.int64).reshape(-1, 3)
    # run_index counts triangle *vertices* (3 per triangle), not triangles.
    run_index = np.asarray(m.run_index, dtype=np.int64) // 3
    run_ids = np.asarray(m.run_original_id, dtype=np.int64)
    if len(run_index) == len(run_ids) + 1 and len(run_ids) and run_index[0] == 0 and run_index[-1] == len(faces) \
            and np.all(np.diff(run_index) >= 0):
        return vertices, faces, np.repeat(run_ids, np.diff(run_index))
    origin = np.full(len(faces), -1, dtype=np.int64)
    for k, oid in enumerate(run_ids):
        origin[run_index[k] : run_index[k + 1]] = oid
    return vertices, faces, origin
