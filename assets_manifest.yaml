# Asset libraries used by the data generator.
#
# The built-in procedural libraries need no files, so everything works offline. User files are
# optional: list each with its sha256 (`sha256sum FILE`); a missing or mismatched file stops the
# run at start with an error naming it. Paths are relative to this manifest.
procedural:
  objects: [dish, bowl, cup, beaker, bottle, test_tube, wine_glass, lid, pane]
  textures: 160        # distinct support-plane textures (datagen/catalog.py)
  environments: 120    # distinct sky / studio environments (datagen/catalog.py)

user:
  models: []           # OBJ / GLB / PLY in metres, e.g. {path: assets/models/flask.glb, sha256: ..., kind: flask}
  environments: []     # HDR / EXR maps, e.g. {path: assets/hdri/lab.exr, sha256: ...}
  textures: []         # PNG / JPG support-plane images, e.g. {path: assets/textures/oak.jpg, sha256: ...}
