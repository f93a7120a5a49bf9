# TransFrag27K-style synthetic dataset. Every range is written [min, max]; min == max fixes a value.
# Override anything on the command line, e.g.
#   make dataset ARGS="num_images=200 resolution=[320,240] render.samples=8 seed=7 output_dir=data/mine"
defaults:
  - _self_
  - preset: null          # fast | paper (conf/dataset/preset/*.yaml)

output_dir: data/transfrag_default
seed: 0
num_images: 24
resolution: [640, 480]    # width, height
shard:
  index: 0                # this job's shard
  count: 1                # >1 writes <output_dir>/shards/<index>; `datagen merge` joins them
prefetch: 1               # scenes prepared ahead in a worker process while Cycles renders (0 = inline)
finalize: true            # write COCO, manifest and preview once all images of this shard exist
assets_manifest: assets_manifest.yaml

render:
  device: CPU             # CPU or GPU (CUDA/OptiX/HIP/Metal, whatever Cycles finds)
  samples: 16
  adaptive_threshold: 0.05
  denoiser: OPENIMAGEDENOISE   # OPENIMAGEDENOISE | OPTIX | NONE
  threads: 0              # 0 = all cores
  # Glass renders black with Blender's default bounce limits: keep these high.
  max_bounces: 16
  transmission_bounces: 16
  glossy_bounces: 8
  diffuse_bounces: 3
  transparent_max_bounces: 16
  caustics: false         # refractive caustics are noisy at low sample counts
  purge_every: 1          # purge orphan data-blocks every N frames (bounded memory)

objects:
  # Target occurrence frequency: relative weight of each kind in the scenes.
  kinds: {dish: 1.0, bowl: 1.0, cup: 1.0, beaker: 1.0, bottle: 1.0, test_tube: 1.0,
          wine_glass: 1.0, lid: 1.0, pane: 1.0}
  per_scene: [1, 2]       # intact objects broken per scene
  user_probability: 0.0   # chance that an object is a user model from the assets manifest
  ranges: {}              # per-kind overrides of the generator ranges, e.g. {cup: {height: [0.08, 0.1]}}

fracture:
  mode_weights: {complete: 0.8, partial: 0.2}
  seed_count: [5, 9]
  seed_noise: 0.15
  seeds_mid_wall: true    # seeds in the wall's middle, jittered along it: cuts cross thin walls near square
  margin: 0.0002          # metres of gap between neighbouring pieces
  recursion: 0
  recursion_fraction: 0.3
  jagged_amplitude: 0.0008
  jagged_resolution: 0.004
  partial_pieces: [1, 2]
  min_dimension: 0.02     # paper: fragments larger than 2 cm in their smallest dimension
  min_thickness: 0.0005   # paper: shards thinner than 0.5 mm are excluded

fragments:
  per_image: [1, 6]       # fragments placed on the table (a partial body counts as one)
  # Every piece of every object on the table, or the scene is drawn again (next sub-seed): no piece
  # under min_dimension, none without a free spot, at most per_image's max. The demo's complete reassembly.
  require_complete: false

materials:
  weights: {glass: 1.0, acrylic: 1.0, colored_crystal: 1.0, colorless_crystal: 1.0, plastic: 1.0}
  glass: {ior: [1.49, 1.53], roughness: [0.0, 0.03], frosted_probability: 0.2,
          frosted_roughness: [0.15, 0.45], absorption_density: [0.0, 2.0]}
  acrylic: {ior: [1.48, 1.50], roughness: [0.0, 0.04], tint_strength: [0.02, 0.08],
            absorption_density: [2.0, 8.0]}
  colorless_crystal: {ior: [1.54, 1.60], dispersion: [0.01, 0.03], roughness: [0.0, 0.01],
                      absorption_density: [4.0, 12.0]}
  # coloured crystal absorbs as coloured glass does: density x (1 - tint) ~ 100-550 /m, so a 3 mm wall passes
  # 20-75 % in its absorbed channels (at the earlier 20-80 it passed 85-95 %: the colour hardly showed)
  colored_crystal: {ior: [1.54, 1.60], dispersion: [0.01, 0.03], roughness: [0.0, 0.01],
                    absorption_density: [150.0, 600.0], saturation: [0.5, 0.95]}
  plastic: {ior: [1.45, 1.52], roughness: [0.05, 0.2], tint_strength: [0.03, 0.12],
            haze: [0.05, 0.25], absorption_density: [2.0, 10.0]}

background:
  procedural_count: 160   # distinct procedural support-plane textures (wood, stone, tiles, ...)
  ids: null               # [first, last] catalogue ids to draw from, e.g. [0, 139] to train, [140, 159] held out
  user_probability: 0.0   # chance of a user image texture from the assets manifest instead
  scale: [0.6, 2.5]       # random affine transform of the texture...
  rotation_deg: [0.0, 360.0]
  shear: [-0.15, 0.15]
  offset: [-1.0, 1.0]
  displacement: [0.0, 0.002]   # ...and bump displacement, metres
  size: 1.5               # plane edge length, metres

environment:
  procedural_count: 120   # distinct procedural environments (sky models, studio gradients)
  ids: null               # [first, last] catalogue ids to draw from (held-out environments)
  user_probability: 0.0   # chance of a user HDRI from the assets manifest instead
  strength: [0.3, 1.5]

lights:
  count: [0, 2]
  types: [POINT, AREA]
  size: [0.05, 0.6]       # metres (point: soft radius; area: edge)
  power: [5.0, 80.0]      # watts
  distance: [0.4, 1.2]
  elevation_deg: [25.0, 85.0]

camera:
  mode_weights: {overhead: 0.5, oblique: 0.5}
  distance: [0.25, 0.45]
  oblique_elevation_deg: [35.0, 70.0]
  overhead_tilt_deg: [0.0, 8.0]
  focal_mm: [30.0, 40.0]
  sensor_width_mm: 36.0
  target_jitter: 0.03     # metres around the fragments' centre

brightness:
  # Average scene brightness: the exposure of each frame is solved so that its mean display
  # brightness (0..1) equals a target drawn from this range (null keeps exposure 0).
  target_mean: [0.3, 0.55]

placement:
  area: [0.2, 0.15]       # table area the fragments are scattered in, metres (x, y)
  gap: 0.004              # minimum clearance between fragment footprints, metres
  max_tries: 200

hydra:
  run:
    dir: ${output_dir}/logs/hydra
  sweep:
    dir: ${output_dir}/shards/_hydra
    subdir: shard_${shard.index}
  job:
    chdir: false
