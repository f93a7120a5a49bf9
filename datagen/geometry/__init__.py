"""Pure-Python geometry (no Blender): parametric transparent objects, Voronoi fracture, fragment labels."""
