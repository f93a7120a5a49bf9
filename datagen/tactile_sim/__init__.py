"""GelSight Mini simulator: fragment mesh + contact -> gel height, RGB frame, ground-truth maps.

numpy / scipy / trimesh only (no Blender).  See docs/tactile.md for the model and conventions.
"""

from datagen.tactile_sim.contact import Contact, fracture_patches, sample_edge_contacts, sensor_axes
from datagen.tactile_sim.depth import penetration_from_mesh, rasterize_depth
from datagen.tactile_sim.gel import contact_mask, gel_height, height_gradient, normals_from_gradient
from datagen.tactile_sim.markers import MarkerSpec
from datagen.tactile_sim.material import MATERIAL_TACTILE, MaterialTactile, apply_material, material_params
from datagen.tactile_sim.optics import (
    LambertianOptics,
    LambertianParams,
    Optics,
    ratio_light_matrix,
    sample_lambertian_params,
)
from datagen.tactile_sim.sensor import MINI, SensorSpec
from datagen.tactile_sim.simulate import SimConfig, TactileSample, simulate_from_penetration, simulate_press
from datagen.tactile_sim.taxim_optics import TaximTableOptics, find_taxim_calibration

__all__ = [
    "MATERIAL_TACTILE",
    "MINI",
    "Contact",
    "LambertianOptics",
    "LambertianParams",
    "MarkerSpec",
    "MaterialTactile",
    "Optics",
    "SensorSpec",
    "SimConfig",
    "TactileSample",
    "TaximTableOptics",
    "apply_material",
    "contact_mask",
    "find_taxim_calibration",
    "fracture_patches",
    "gel_height",
    "height_gradient",
    "material_params",
    "normals_from_gradient",
    "penetration_from_mesh",
    "rasterize_depth",
    "ratio_light_matrix",
    "sample_edge_contacts",
    "sample_lambertian_params",
    "sensor_axes",
    "simulate_from_penetration",
    "simulate_press",
]
