"""Environment lighting: Nishita physical skies, studio gradients with softbox bands, user HDRIs."""
from __future__ import annotations

import math

import bpy


def _gradient(nodes, links, env: dict):
    coord = nodes.new("ShaderNodeTexCoord")
    sep = nodes.new("ShaderNodeSeparateXYZ")
    links.new(coord.outputs["Generated"], sep.inputs["Vector"])
    remap = nodes.new("ShaderNodeMapRange")
    remap.interpolation_type = "SMOOTHSTEP"
    h, soft = float(env["horizon"]), float(env["softness"])
    remap.inputs["From Min"].default_value = h - soft
    remap.inputs["From Max"].default_value = h + soft
    links.new(sep.outputs["Z"], remap.inputs["Value"])
    mix = nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    links.new(remap.outputs["Result"], mix.inputs["Factor"])
    mix.inputs["A"].default_value = (*env["bottom_color"], 1.0)
    mix.inputs["B"].default_value = (*env["top_color"], 1.0)
    color = mix.outputs["Result"]
    for k in range(int(env["bands"])):
        # a softbox: a bright cone around a fixed direction
        az = math.radians(env["rotation_deg"] + 120.0 * k)
        direction = (math.cos(az) * 0.6, math.sin(az) * 0.6, 0.8)
        dot = nodes.new("ShaderNodeVectorMath")
        dot.operation = "DOT_PRODUCT"
        links.new(coord.outputs["Generated"], dot.inputs[0])
        dot.inputs[1].default_value = direction
        cone = nodes.new("ShaderNodeMapRange")
        cone.interpolation_type = "SMOOTHERSTEP"
        cone.inputs["From Min"].default_value = 0.9
        cone.inputs["From Max"].default_value = 0.97
        cone.inputs["To Max"].default_value = float(env["band_strength"])
        links.new(dot.outputs["Value"], cone.inputs["Value"])
        add = nodes.new("ShaderNodeMix")
        add.data_type = "RGBA"
        add.blend_type = "ADD"
        add.inputs["Factor"].default_value = 1.0
        links.new(color, add.inputs["A"])
        links.new(cone.outputs["Result"], add.inputs["B"])
        color = add.outputs["Result"]
    return color


def build_world(env: dict) -> bpy.types.World:
    world = bpy.data.worlds.new("environment")
    world.use_nodes = True
    nodes, links = world.node_tree.nodes, world.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputWorld")
    bg = nodes.new("ShaderNodeBackground")
    bg.inputs["Strength"].default_value = float(env["strength"])
    if env["source"] == "user":
        tex = nodes.new("ShaderNodeTexEnvironment")
        tex.image = bpy.data.images.load(env["file"], check_existing=True)
        mapping = nodes.new("ShaderNodeMapping")
        mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(env["rotation_deg"]))
        coord = nodes.new("ShaderNodeTexCoord")
        links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
        links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
        color = tex.outputs["Color"]
    elif env["family"] == "sky":
        sky = nodes.new("ShaderNodeTexSky")
        sky.sky_type = "NISHITA"
        sky.sun_elevation = math.radians(env["sun_elevation_deg"])
        sky.sun_rotation = math.radians(env["sun_rotation_deg"])
        sky.air_density = float(env["air_density"])
        sky.dust_density = float(env["dust_density"])
        sky.ozone_density = float(env["ozone_density"])
        color = sky.outputs["Color"]
        # Nishita is in physical units (very bright); scale to indoor-like levels
        bg.inputs["Strength"].default_value = float(env["strength"]) * 0.08
    else:
        color = _gradient(nodes, links, env)
    links.new(color, bg.inputs["Color"])
    links.new(bg.outputs["Background"], out.inputs["Surface"])
    bpy.context.scene.world = world
    return world
