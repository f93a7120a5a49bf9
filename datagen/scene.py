"""Sampling one scene (objects, fracture, materials, placement, background, lights, camera).

Pure Python: the result is a :class:`SceneSpec` that the Blender side renders as it is, so every
random decision lives here, is driven by one explicit generator, and can be tested without bpy.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from datagen.assets import AssetLibrary
from datagen.camera import sample_camera
from datagen.catalog import procedural_environment, procedural_texture
from datagen.geometry.fracture import FractureConfig, fracture_object
from datagen.geometry.objects import DEFAULT_RANGES, ParametricObject, make_object
from datagen.materials import sample_material
from datagen.placement import TableLayout
from datagen.ranges import integer, uniform, weighted_choice


@dataclass
class SceneFragment:
    instance_id: int
    fragment_id: str
    object_id: str
    object_kind: str
    mesh: trimesh.Trimesh
    fractured_faces: np.ndarray
    pose_world: np.ndarray
    to_parent: np.ndarray
    material: dict
    shape_class: str
    fracture_mode: str
    is_body: bool

    def meta(self) -> dict:
        return {"instance_id": self.instance_id, "fragment_id": self.fragment_id,
                "object_id": self.object_id, "object_kind": self.object_kind,
                "material": self.material["class"], "material_params": self.material,
                "shape_class": self.shape_class, "fracture_mode": self.fracture_mode,
                "is_body": self.is_body, "pose_world": self.pose_world.tolist(),
                "to_parent": self.to_parent.tolist(), "mesh_file": f"meshes/{self.fragment_id}.ply",
                "fractured_face_fraction": float(self.fractured_faces.mean()) if len(self.fractured_faces) else 0.0}


@dataclass
class SceneSpec:
    stem: str
    width: int
    height: int
    fragments: list[SceneFragment]
    background: dict
    environment: dict
    lights: list[dict]
    camera: dict
    brightness_target: float | None
    objects: list[dict] = field(default_factory=list)
    dropped: list[str] = field(default_factory=list)

    def meta(self) -> dict:
        """Everything sampled, as JSON-ready values (meshes are written separately)."""
        return {"background": self.background, "environment": self.environment, "lights": self.lights,
                "brightness_target": self.brightness_target, "objects": self.objects,
                "dropped": self.dropped}


def fracture_config(cfg: Mapping[str, Any], mode: str) -> FractureConfig:
    return FractureConfig(
        seed_count=tuple(cfg["seed_count"]), seed_noise=float(cfg["seed_noise"]), margin=float(cfg["margin"]),
        recursion=int(cfg["recursion"]), recursion_fraction=float(cfg["recursion_fraction"]),
        jagged_amplitude=float(cfg["jagged_amplitude"]), jagged_resolution=float(cfg["jagged_resolution"]),
        mode=mode, partial_pieces=tuple(cfg["partial_pieces"]), min_dimension=float(cfg["min_dimension"]),
        min_thickness=float(cfg["min_thickness"]), seeds_mid_wall=bool(cfg.get("seeds_mid_wall", False)))


def _user_object(lib: AssetLibrary, rng: np.random.Generator) -> ParametricObject:
    asset = lib.models[int(rng.integers(len(lib.models)))]
    mesh = trimesh.load(asset.path, force="mesh")
    if not mesh.is_watertight:
        raise ValueError(f"{asset.path}: user model is not watertight; fracture needs a closed mesh")
    mesh.apply_translation([-mesh.centroid[0], -mesh.centroid[1], -mesh.bounds[0, 2]])
    return ParametricObject(kind=asset.kind or asset.path.stem, mesh=mesh, params={"user_file": 1.0})


def _sample_objects(cfg: Mapping[str, Any], stem: str, lib: AssetLibrary,
                    rng: np.random.Generator) -> tuple[list[tuple[str, ParametricObject, dict, str, list]], list]:
    """Make and break the scene's intact objects; return them with their fragments."""
    objects, dropped = [], []
    overrides = cfg["objects"].get("ranges") or {}
    for o in range(integer(rng, cfg["objects"]["per_scene"])):
        object_id = f"{stem}_o{o}"
        if lib.models and rng.uniform() < float(cfg["objects"].get("user_probability", 0.0)):
            obj = _user_object(lib, rng)
        else:
            kind = weighted_choice(rng, cfg["objects"]["kinds"])
            ranges = {**DEFAULT_RANGES[kind], **{k: tuple(v) for k, v in (overrides.get(kind) or {}).items()}}
            obj = make_object(kind, rng, ranges)
        material_class = weighted_choice(rng, cfg["materials"]["weights"])
        material = sample_material(material_class, cfg["materials"][material_class], rng)
        mode = weighted_choice(rng, cfg["fracture"]["mode_weights"])
        result = fracture_object(obj, fracture_config(cfg["fracture"], mode), rng)
        dropped += [f"{object_id}_f{i:02d}: {why}" for i, why in result.dropped]
        objects.append((object_id, obj, material, mode, result.fragments))
    return objects, dropped


def _catalogue_id(section: Mapping[str, Any], rng: np.random.Generator) -> int:
    """A procedural catalogue entry, restricted to ``ids`` when set (held-out backgrounds/environments)."""
    first, last = section.get("ids") or (0, int(section["procedural_count"]) - 1)
    return int(rng.integers(int(first), int(last) + 1))


class IncompleteScene(RuntimeError):
    """``fragments.require_complete``: a piece of an object stays off the table (the scene is drawn again)."""


def sample_scene(cfg: Mapping[str, Any], index: int, lib: AssetLibrary, rng: np.random.Generator) -> SceneSpec:
    """Sample the complete scene of image ``index``."""
    stem = f"{index:06d}"
    width, height = (int(v) for v in cfg["resolution"])
    objects, dropped = _sample_objects(cfg, stem, lib, rng)
    candidates = [(oid, obj, mat, mode, frag) for oid, obj, mat, mode, frags in objects for frag in frags]
    order = rng.permutation(len(candidates))
    # a partially fractured body goes first: it is the scene's reference for gap matching
    order = sorted(order, key=lambda i: not candidates[i][4].is_body)
    wanted = integer(rng, cfg["fragments"]["per_image"])
    complete = bool(cfg["fragments"].get("require_complete", False))
    if complete:
        wanted = len(candidates)
        if dropped or wanted > int(cfg["fragments"]["per_image"][1]):
            raise IncompleteScene(f"image {stem}: {len(candidates)} pieces, {len(dropped)} dropped "
                                  f"({'; '.join(dropped) or 'more than fragments.per_image allows'})")
    layout = TableLayout(tuple(cfg["placement"]["area"]), float(cfg["placement"]["gap"]))
    fragments: list[SceneFragment] = []
    for i in order:
        if len(fragments) >= wanted:
            break
        oid, obj, material, mode, frag = candidates[i]
        placed = layout.try_place(frag.mesh, rng, int(cfg["placement"]["max_tries"]))
        fid = f"{oid}_f{frag.index:02d}"
        if placed is None:
            dropped.append(f"{fid}: no free spot on the table")
            continue
        fragments.append(SceneFragment(
            instance_id=len(fragments) + 1, fragment_id=fid, object_id=oid, object_kind=obj.kind,
            mesh=frag.mesh, fractured_faces=np.asarray(frag.fractured_faces, bool), pose_world=placed.pose,
            to_parent=np.asarray(frag.to_parent, float), material=material, shape_class=frag.shape_class,
            fracture_mode=mode, is_body=bool(frag.is_body)))
    if complete and len(fragments) < len(candidates):
        raise IncompleteScene(f"image {stem}: {len(candidates) - len(fragments)} of {len(candidates)} pieces "
                              "found no free spot on the table")
    if not fragments:
        raise RuntimeError(f"image {stem}: no fragment could be placed; widen placement.area or "
                           "lower fracture.min_dimension")
    centre = np.mean([f.pose_world[:3, 3] for f in fragments], axis=0) * np.array([1, 1, 0])

    bg_cfg, env_cfg = cfg["background"], cfg["environment"]
    if lib.textures and rng.uniform() < float(bg_cfg["user_probability"]):
        tex = lib.textures[int(rng.integers(len(lib.textures)))]
        background: dict[str, Any] = {"source": "user", "file": str(tex.path), "sha256": tex.sha256}
    else:
        background = {"source": "procedural", **procedural_texture(_catalogue_id(bg_cfg, rng))}
    background["affine"] = {"scale": uniform(rng, bg_cfg["scale"]),
                            "rotation_deg": uniform(rng, bg_cfg["rotation_deg"]),
                            "shear": uniform(rng, bg_cfg["shear"]),
                            "offset": [uniform(rng, bg_cfg["offset"]), uniform(rng, bg_cfg["offset"])]}
    background["displacement"] = uniform(rng, bg_cfg["displacement"])
    background["size"] = float(bg_cfg["size"])

    if lib.environments and rng.uniform() < float(env_cfg["user_probability"]):
        hdri = lib.environments[int(rng.integers(len(lib.environments)))]
        environment: dict[str, Any] = {"source": "user", "file": str(hdri.path), "sha256": hdri.sha256,
                                       "rotation_deg": float(rng.uniform(0, 360))}
    else:
        environment = {"source": "procedural",
                       **procedural_environment(_catalogue_id(env_cfg, rng))}
    environment["strength"] = uniform(rng, env_cfg["strength"])

    light_cfg = cfg["lights"]
    lights = []
    for _ in range(integer(rng, light_cfg["count"])):
        elev, azim = np.deg2rad(uniform(rng, light_cfg["elevation_deg"])), rng.uniform(0, 2 * np.pi)
        dist = uniform(rng, light_cfg["distance"])
        pos = centre + dist * np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])
        lights.append({"type": str(light_cfg["types"][int(rng.integers(len(light_cfg["types"])))]),
                       "location": pos.tolist(), "target": centre.tolist(), "size": uniform(rng, light_cfg["size"]),
                       "power": uniform(rng, light_cfg["power"]),
                       "color_temperature_k": float(rng.uniform(3000, 7500))})

    # every vertex of every fragment, to frame them all
    points = np.concatenate([trimesh.transform_points(f.mesh.vertices, f.pose_world) for f in fragments])
    fit_radius = float(np.linalg.norm(points - centre, axis=1).max()) + float(cfg["camera"]["target_jitter"])
    camera = sample_camera(cfg["camera"], centre, width, height, rng, fit_radius=fit_radius)
    target = cfg["brightness"]["target_mean"]
    return SceneSpec(stem=stem, width=width, height=height, fragments=fragments, background=background,
                     environment=environment, lights=lights, camera=camera,
                     brightness_target=None if target is None else uniform(rng, target),
                     objects=[{"object_id": oid, "kind": obj.kind, "params": obj.params,
                               "material": mat["class"], "fracture_mode": mode, "pieces": len(frags)}
                              for oid, obj, mat, mode, frags in objects],
                     dropped=dropped)
