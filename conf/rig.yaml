# The rig: python -m hardware.cli run            (simulated rig, the default)
#          python -m hardware.cli run rig=real    (UR5 + AG-95 + two GelSight Minis + RealSense)
# Same runtime code for both; only this config differs.  Units: metres, radians, seconds, percent.
defaults:
  - rig: sim
  - _self_

run:
  out_dir: outputs/rig_run        # run log: steps/NNN_<step>.json + images/
  seed: 0
  dry_run: false                  # log every command, move nothing
  resume: false                   # continue the run in out_dir from its log
  max_fragments: 8
  locating_grasp: false           # one more grasp per piece at another angle, to find where it lies (stored plan)

models:
  segmenter: null                 # exported TransFragNet model.onnx (training/export.py)
  classifier: null                # optional exported material classifier (.onnx)
  contact_unet: null              # optional exported tactile U-Net (.onnx); null = threshold

database: ${run.out_dir}/fragments.sqlite

safety:                           # hardware/safety.py: every command is checked against these
  workspace_min: [-0.45, -0.75, 0.005]   # TCP box in the robot base frame (table top at z = 0)
  workspace_max: [0.45, -0.15, 0.60]
  arm_min: [-1.2, -1.2, 0.03]     # box the elbow, wrists and flange stay in along every move (floor: off the table)
  arm_max: [1.2, 1.2, 1.2]        # (shrink x/y to keep the arm from a wall or people beside the cell)
  path_tolerance: 0.001           # m: moves are checked at samples no tracked point moves 2x this between
  joint_min: [-6.2832, -3.1416, -3.1416, -6.2832, -6.2832, -6.2832]
  joint_max: [6.2832, 0.0, 3.1416, 6.2832, 6.2832, 6.2832]
  max_linear_speed: 0.25
  max_linear_accel: 0.5
  max_joint_speed: 1.0
  max_joint_accel: 1.4
  max_tool_tilt_deg: 30.0         # the tool points down (within this) at every target and along every line
  max_path_tilt_deg: 40.0         # ... and within this along a joint move (joint space bends the tilt a little)
  max_gripper_force: 30.0         # fragile-glass cap (AG-95: 20 % ~ 45 N, 100 % ~ 160 N)
  min_gripper_force: 20.0

motion:
  linear_speed: 0.10
  linear_accel: 0.30
  joint_speed: 0.6
  joint_accel: 0.8
  approach_height: 0.06           # m above the sampling pose for approach / retreat
  press_force: 25.0               # % while sampling a fracture edge with the Minis
  place_clearance: 0.004          # m above the table when releasing a fragment

gripper_geometry:                 # in the TCP frame (TCP = between the fingertips)
  closing_axis: [0.0, 1.0, 0.0]   # the fingers move along +-this axis
  stroke_m: 0.095                 # AG-95 full opening
  pad_centre_height_m: 0.0065     # gel centre above the fingertip's lowest point

hydra:
  run:
    dir: ${run.out_dir}/hydra
  job:
    chdir: false
