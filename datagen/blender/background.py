"""The support plane: a procedural or user texture under a random affine transform and bump."""
from __future__ import annotations

import math

import bpy


def _ramp(nodes, links, fac_socket, color_a, color_b):
    ramp = nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = (*color_a, 1.0)
    ramp.color_ramp.elements[1].color = (*color_b, 1.0)
    links.new(fac_socket, ramp.inputs["Fac"])
    return ramp.outputs["Color"]


def _pattern(nodes, links, vector, tex: dict):
    """Colour and height sockets of one procedural family."""
    family, scale = tex["family"], tex["pattern_scale"]
    a, b = tex["color_a"], tex["color_b"]
    if family in ("wood", "marble"):
        wave = nodes.new("ShaderNodeTexWave")
        wave.wave_type = "RINGS" if family == "wood" else "BANDS"
        wave.inputs["Scale"].default_value = scale * (0.3 if family == "wood" else 0.15)
        wave.inputs["Distortion"].default_value = tex["distortion"] * (1.0 if family == "wood" else 4.0)
        wave.inputs["Detail"].default_value = tex["detail"]
        links.new(vector, wave.inputs["Vector"])
        fac = wave.outputs["Fac"]
    elif family in ("tiles", "brick"):
        brick = nodes.new("ShaderNodeTexBrick")
        brick.inputs["Color1"].default_value = (*a, 1.0)
        brick.inputs["Color2"].default_value = (*[c * 0.85 for c in a], 1.0)
        brick.inputs["Mortar"].default_value = (*b, 1.0)
        brick.inputs["Scale"].default_value = scale * 0.3
        brick.inputs["Mortar Size"].default_value = tex["mortar"]
        if family == "tiles":
            brick.offset = 0.0
            brick.inputs["Brick Width"].default_value = 0.5
            brick.inputs["Row Height"].default_value = 0.5
        links.new(vector, brick.inputs["Vector"])
        return brick.outputs["Color"], brick.outputs["Fac"]
    elif family == "checker":
        chk = nodes.new("ShaderNodeTexChecker")
        chk.inputs["Color1"].default_value = (*a, 1.0)
        chk.inputs["Color2"].default_value = (*b, 1.0)
        chk.inputs["Scale"].default_value = scale * 0.5
        links.new(vector, chk.inputs["Vector"])
        return chk.outputs["Color"], chk.outputs["Fac"]
    elif family == "fabric":
        # a weave: two perpendicular sine bands multiplied
        w1, w2 = nodes.new("ShaderNodeTexWave"), nodes.new("ShaderNodeTexWave")
        w1.bands_direction, w2.bands_direction = "X", "Y"
        for w in (w1, w2):
            w.inputs["Scale"].default_value = scale * 3.0
            w.inputs["Distortion"].default_value = 0.3
            links.new(vector, w.inputs["Vector"])
        mul = nodes.new("ShaderNodeMath")
        mul.operation = "MULTIPLY"
        links.new(w1.outputs["Fac"], mul.inputs[0])
        links.new(w2.outputs["Fac"], mul.inputs[1])
        fac = mul.outputs["Value"]
    elif family == "voronoi":
        vor = nodes.new("ShaderNodeTexVoronoi")
        vor.inputs["Scale"].default_value = scale
        links.new(vector, vor.inputs["Vector"])
        fac = vor.outputs["Distance"]
    else:  # stone, metal, paper, noise, plain
        noise = nodes.new("ShaderNodeTexNoise")
        stretch = nodes.new("ShaderNodeMapping")
        # brushed metal: noise stretched along one axis
        stretch.inputs["Scale"].default_value = (1.0, 40.0, 1.0) if family == "metal" else (1.0, 1.0, 1.0)
        links.new(vector, stretch.inputs["Vector"])
        links.new(stretch.outputs["Vector"], noise.inputs["Vector"])
        noise.inputs["Scale"].default_value = {"paper": 4.0 * scale, "plain": 0.5}.get(family, scale)
        noise.inputs["Detail"].default_value = tex["detail"] * (2 if family == "stone" else 1)
        noise.inputs["Distortion"].default_value = tex["distortion"] * (0.1 if family == "plain" else 1.0)
        fac = noise.outputs["Fac"]
        if family == "plain":
            b = [0.9 * c + 0.1 * d for c, d in zip(a, b, strict=True)]
    return _ramp(nodes, links, fac, a, b), fac


def _affine(nodes, links, affine: dict):
    """UV -> shear -> mapping (offset, rotation, scale): the paper's random texture affine."""
    coord = nodes.new("ShaderNodeTexCoord")
    sep = nodes.new("ShaderNodeSeparateXYZ")
    links.new(coord.outputs["UV"], sep.inputs["Vector"])
    shear = nodes.new("ShaderNodeMath")
    shear.operation = "MULTIPLY_ADD"
    links.new(sep.outputs["Y"], shear.inputs[0])
    shear.inputs[1].default_value = float(affine["shear"])
    links.new(sep.outputs["X"], shear.inputs[2])
    comb = nodes.new("ShaderNodeCombineXYZ")
    links.new(shear.outputs["Value"], comb.inputs["X"])
    links.new(sep.outputs["Y"], comb.inputs["Y"])
    links.new(sep.outputs["Z"], comb.inputs["Z"])
    mapping = nodes.new("ShaderNodeMapping")
    mapping.inputs["Location"].default_value = (*affine["offset"], 0.0)
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(affine["rotation_deg"]))
    s = float(affine["scale"])
    mapping.inputs["Scale"].default_value = (s, s, s)
    links.new(comb.outputs["Vector"], mapping.inputs["Vector"])
    return mapping.outputs["Vector"]


def build_support_plane(spec: dict) -> bpy.types.Object:
    size = float(spec["size"])
    mesh = bpy.data.meshes.new("support_plane")
    h = size / 2
    mesh.from_pydata([(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)], [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    for loop, co in zip(uv.data, [(0, 0), (size, 0), (size, size), (0, size)], strict=True):
        loop.uv = co  # UV in metres so texture scale is physical
    obj = bpy.data.objects.new("support_plane", mesh)
    obj.pass_index = 0
    bpy.context.scene.collection.objects.link(obj)

    mat = bpy.data.materials.new("support_plane")
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    vector = _affine(nodes, links, spec["affine"])
    if spec["source"] == "user":
        img = nodes.new("ShaderNodeTexImage")
        img.image = bpy.data.images.load(spec["file"], check_existing=True)
        img.extension = "REPEAT"
        links.new(vector, img.inputs["Vector"])
        color, height = img.outputs["Color"], img.outputs["Color"]
        bsdf.inputs["Roughness"].default_value = 0.6
    else:
        color, height = _pattern(nodes, links, vector, spec)
        bsdf.inputs["Roughness"].default_value = float(spec["roughness"])
        bsdf.inputs["Metallic"].default_value = float(spec["metallic"])
    links.new(color, bsdf.inputs["Base Color"])
    if spec["displacement"] > 0:
        bump = nodes.new("ShaderNodeBump")
        bump.inputs["Distance"].default_value = float(spec["displacement"])
        links.new(height, bump.inputs["Height"])
        links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    mesh.materials.append(mat)
    return obj
