"""Turn a SceneSpec into Blender data: fragment meshes, lights, camera, plane and world."""
from __future__ import annotations

import math

import bpy
import numpy as np
import trimesh
from mathutils import Matrix

from datagen.blender.background import build_support_plane
from datagen.blender.materials import build_material
from datagen.blender.world import build_world
from datagen.scene import SceneSpec

# OpenCV camera (x right, y down, z forward) -> Blender camera (x right, y up, -z forward)
_CV_TO_BLENDER_CAM = np.diag([1.0, -1.0, -1.0, 1.0])


def mesh_to_blender(name: str, mesh: trimesh.Trimesh, sharp_angle_deg: float = 30.0) -> bpy.types.Mesh:
    """Copy a triangle mesh into Blender with smooth shading split at sharp (e.g. fracture) edges."""
    verts = np.asarray(mesh.vertices, dtype=np.float32)
    faces = np.asarray(mesh.faces, dtype=np.int32)
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(verts))
    me.vertices.foreach_set("co", verts.ravel())
    me.loops.add(faces.size)
    me.loops.foreach_set("vertex_index", faces.ravel())
    me.polygons.add(len(faces))
    me.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    me.update(calc_edges=True)
    me.polygons.foreach_set("use_smooth", np.ones(len(faces), dtype=bool))
    # Corner normals split at edges marked sharp, so curved walls look smooth and breaks stay crisp.
    adj_edges = np.sort(mesh.face_adjacency_edges, axis=1).astype(np.int64)
    sharp_pairs = adj_edges[mesh.face_adjacency_angles > math.radians(sharp_angle_deg)]
    edge_verts = np.zeros(len(me.edges) * 2, dtype=np.int32)
    me.edges.foreach_get("vertices", edge_verts)
    edge_verts = np.sort(edge_verts.reshape(-1, 2), axis=1).astype(np.int64)
    n = len(verts)
    sharp = np.isin(edge_verts[:, 0] * n + edge_verts[:, 1], sharp_pairs[:, 0] * n + sharp_pairs[:, 1])
    attr = me.attributes.new("sharp_edge", "BOOLEAN", "EDGE")
    attr.data.foreach_set("value", sharp)
    me.update()
    return me


def _light(spec: dict, index: int) -> bpy.types.Object:
    data = bpy.data.lights.new(f"light_{index}", type=spec["type"])
    data.energy = float(spec["power"])
    if spec["type"] == "AREA":
        data.size = float(spec["size"])
    else:
        data.shadow_soft_size = float(spec["size"]) / 2
    data.use_nodes = False
    # colour temperature as an RGB tint (Blender's blackbody node would need a node tree per light)
    data.color = _blackbody_rgb(spec["color_temperature_k"])
    obj = bpy.data.objects.new(f"light_{index}", data)
    loc, target = np.array(spec["location"]), np.array(spec["target"])
    obj.location = loc
    direction = target - loc
    obj.rotation_euler = _track_quat(direction).to_euler()
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _track_quat(direction: np.ndarray):
    from mathutils import Vector

    return Vector(direction.tolist()).to_track_quat("-Z", "Y")


def _blackbody_rgb(kelvin: float) -> tuple[float, float, float]:
    """Approximate linear RGB of a black body, normalised to max 1 (fit of CIE data, 1000-40000 K)."""
    t = kelvin / 100.0
    r = 1.0 if t <= 66 else min(1.0, 1.292936 * (t - 60) ** -0.1332047)
    g = (0.3900816 * math.log(t) - 0.6318414) if t <= 66 else 1.129891 * (t - 60) ** -0.0755148
    b = 1.0 if t >= 66 else (0.0 if t <= 19 else 0.5432068 * math.log(t - 10) - 1.1962541)
    rgb = [max(0.0, min(1.0, c)) for c in (r, g, b)]
    return (rgb[0] ** 2.2, rgb[1] ** 2.2, rgb[2] ** 2.2)


def _camera(spec: dict, width: int, height: int) -> bpy.types.Object:
    data = bpy.data.cameras.new("camera")
    data.sensor_fit = "HORIZONTAL"
    data.sensor_width = float(spec["sensor_width_mm"])
    data.lens = float(spec["focal_mm"])
    data.clip_start, data.clip_end = 0.01, 20.0
    obj = bpy.data.objects.new("camera", data)
    obj.matrix_world = Matrix((np.asarray(spec["cam_to_world"]) @ _CV_TO_BLENDER_CAM).tolist())
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.scene.camera = obj
    return obj


def build_scene(spec: SceneSpec) -> None:
    """Create every object of the scene in the (already emptied) current Blender scene."""
    for frag in spec.fragments:
        me = mesh_to_blender(frag.fragment_id, frag.mesh)
        me.materials.append(build_material(frag.fragment_id, frag.material))
        obj = bpy.data.objects.new(frag.fragment_id, me)
        obj.matrix_world = Matrix(frag.pose_world.tolist())
        obj.pass_index = frag.instance_id  # the object-ID pass gives the instance map
        bpy.context.scene.collection.objects.link(obj)
    build_support_plane(spec.background)
    build_world(spec.environment)
    for i, light in enumerate(spec.lights):
        _light(light, i)
    _camera(spec.camera, spec.width, spec.height)
