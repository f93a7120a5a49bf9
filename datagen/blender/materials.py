"""Shader node trees of the five material classes, built from the dicts of datagen.materials.

Glass and acrylic use the Principled BSDF; crystals use three channel-separated Refraction BSDFs
with slightly different IORs (dispersion), as the paper describes; all get volume absorption so
thick edges pick up colour like real glass.
"""
from __future__ import annotations

import bpy


def _absorption(nodes, links, out, material: dict) -> None:
    vol = nodes.new("ShaderNodeVolumeAbsorption")
    vol.inputs["Color"].default_value = (*material["absorption_color"], 1.0)
    vol.inputs["Density"].default_value = float(material["absorption_density"])
    links.new(vol.outputs["Volume"], out.inputs["Volume"])


def _principled(nodes, material: dict):
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Base Color"].default_value = (*material["color"], 1.0)
    bsdf.inputs["Transmission Weight"].default_value = 1.0
    bsdf.inputs["Roughness"].default_value = float(material["roughness"])
    bsdf.inputs["IOR"].default_value = float(material["ior"])
    return bsdf


def _frosting(nodes, links, bsdf, material: dict) -> None:
    """Frosted glass: procedural noise drives the normals of a rougher surface."""
    noise = nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = float(material["noise_scale"])
    noise.inputs["Detail"].default_value = 8.0
    bump = nodes.new("ShaderNodeBump")
    bump.inputs["Strength"].default_value = float(material["noise_strength"])
    bump.inputs["Distance"].default_value = 0.0005
    links.new(noise.outputs["Fac"], bump.inputs["Height"])
    links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])


def _crystal(nodes, links, material: dict):
    """RGB-separated refraction (one IOR per channel) plus a Fresnel-weighted glossy reflection."""
    ior, d = float(material["ior"]), float(material["dispersion"])
    add_prev = None
    for channel, offset in ((0, -d), (1, 0.0), (2, d)):
        refr = nodes.new("ShaderNodeBsdfRefraction")
        color = [0.0, 0.0, 0.0, 1.0]
        color[channel] = 1.0
        refr.inputs["Color"].default_value = color
        refr.inputs["IOR"].default_value = ior + offset
        refr.inputs["Roughness"].default_value = float(material["roughness"])
        if add_prev is None:
            add_prev = refr.outputs["BSDF"]
        else:
            add = nodes.new("ShaderNodeAddShader")
            links.new(add_prev, add.inputs[0])
            links.new(refr.outputs["BSDF"], add.inputs[1])
            add_prev = add.outputs["Shader"]
    glossy = nodes.new("ShaderNodeBsdfGlossy")
    glossy.inputs["Roughness"].default_value = float(material["roughness"])
    fresnel = nodes.new("ShaderNodeFresnel")
    fresnel.inputs["IOR"].default_value = ior
    mix = nodes.new("ShaderNodeMixShader")
    links.new(fresnel.outputs["Fac"], mix.inputs["Fac"])
    links.new(add_prev, mix.inputs[1])
    links.new(glossy.outputs["BSDF"], mix.inputs[2])
    return mix.outputs["Shader"]


def _light_shadows(nodes, links, shader, material: dict):
    """Let shadow rays through as tinted transparency.

    With refractive caustics off (they are noise at our sample counts), a glass shard would cast a
    fully black shadow and look dark against the table seen through it; real glass casts a light
    shadow. Shadow rays therefore see a Transparent BSDF, while camera and bounce rays see the glass.
    """
    path = nodes.new("ShaderNodeLightPath")
    clear = nodes.new("ShaderNodeBsdfTransparent")
    clear.inputs["Color"].default_value = (*material.get("color", [1.0, 1.0, 1.0]), 1.0)
    mix = nodes.new("ShaderNodeMixShader")
    links.new(path.outputs["Is Shadow Ray"], mix.inputs["Fac"])
    links.new(shader, mix.inputs[1])
    links.new(clear.outputs["BSDF"], mix.inputs[2])
    return mix.outputs["Shader"]


def build_material(name: str, material: dict) -> bpy.types.Material:
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    kind = material["class"]
    if kind in ("colorless_crystal", "colored_crystal"):
        links.new(_light_shadows(nodes, links, _crystal(nodes, links, material), material), out.inputs["Surface"])
    else:
        bsdf = _principled(nodes, material)
        shader = bsdf.outputs["BSDF"]
        if kind == "glass" and material.get("frosted"):
            _frosting(nodes, links, bsdf, material)
        if kind == "plastic":
            # haze: a little diffuse transmission scatters light like cheap moulded plastic
            haze = nodes.new("ShaderNodeBsdfTranslucent")
            haze.inputs["Color"].default_value = (*material["color"], 1.0)
            mix = nodes.new("ShaderNodeMixShader")
            mix.inputs["Fac"].default_value = float(material["haze"])
            links.new(shader, mix.inputs[1])
            links.new(haze.outputs["BSDF"], mix.inputs[2])
            shader = mix.outputs["Shader"]
        links.new(_light_shadows(nodes, links, shader, material), out.inputs["Surface"])
    _absorption(nodes, links, out, material)
    return mat
