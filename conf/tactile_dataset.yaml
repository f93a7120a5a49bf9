# Simulated GelSight Mini frames for the fragments of a dataset made by `make dataset`.
#   python -m datagen.tactile_dataset dataset_dir=data/transfrag_default [overrides]
# Every range is written [min, max]; min == max fixes a value. Each frame is drawn from its own seed
# (seed + fragment id + contact index), so a rerun into the same output_dir renders only missing frames.
dataset_dir: null             # root of the visual dataset (meshes/ and meta/); required
output_dir: ${dataset_dir}/tactile
seed: 0
contacts_per_edge: 3          # presses per fracture "edge" (nearly flat connected patch of fracture faces)
depth_range_mm: [0.4, 1.2]    # press depth past first touch
max_frames_per_fragment: 24   # cap on contacts per fragment (a seeded subset when there are more); null = all
tilt_deg: 8.0                 # finger tilt away from the patch normal (a gripper never lands square)
rotation_jitter_deg: 20.0     # sensor rotation about the press axis around the patch's long axis
fallback_detection: true      # meshes without per-face labels: guess fracture faces geometrically (else error)
material_model: false         # true: edge rounding, break ripple, stiffness and roughness depend on the material

sensor:                       # processed GelSight Mini output
  width_px: 320
  height_px: 240
  mm_per_px: 0.0634

optics: lambertian            # lambertian (randomised three-LED model) | taxim (measured tables, pip install taxim)

variation:                    # drawn per frame so a model cannot latch onto one sensor's artefacts
  optics: 1.0                 # scale of LED placement/intensity/crosstalk/vignetting/texture jitter (0 = nominal)
  led_gain: [0.85, 1.15]      # overall LED brightness (exposure) factor
  noise_dn: [0.8, 2.0]        # Gaussian read noise, 8-bit DN
  background_frames: [1, 8]   # captures averaged into the no-contact reference frame
  gel_sigma_mm: [0.10, 0.16]  # gel smoothing length (how far the skin bridges sharp edges)
  shear_mm: 0.25              # maximum in-plane shear of the touched region (markers only)

markers:
  enabled: false              # printed dots on the gel
  spacing_mm: [1.6, 2.0]
  radius_mm: [0.18, 0.25]

limit_fragments: null         # process only the first N fragments (quick looks); run-only
workers: 1                    # >1: fragments in parallel processes
progress: true
finalize: true                # write preview.png, dataset.json and manifest.json at the end
preview:
  max_frames: 24
  cols: 4

hydra:
  run:
    dir: outputs/tactile_dataset/${now:%Y-%m-%d}/${now:%H-%M-%S}   # not in output_dir: the manifest stays valid
  job:
    chdir: false
