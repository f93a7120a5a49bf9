# Simulated rig (hardware/sim): kinematic UR5, simulated AG-95, GelSight simulator on the true
# fragment meshes, and a camera that replays a pre-rendered dataset image (docs/dataset_format.md).
kind: sim
arm:
  host: null
  tcp_offset: [0.0, 0.0, 0.20, 0.0, 0.0, 0.0]   # flange -> TCP (UR pose vector)
  observe_joints: null            # null: solved so the in-hand camera sits where the image was rendered
gripper:
  driver: sim                     # hardware/grippers.py: the simulated AG-95 (hardware/sim/world.py)
tactile:
  left: {serial: SIM-LEFT}
  right: {serial: SIM-RIGHT}
camera:
  serial: null
calibration: null                 # null: the simulator's exact mounting transforms
sim:
  dataset: ???                    # a dataset root (images/, depth/, meta/, meshes/)
  stem: null                      # null: the first complete sample
  world_in_base: [0.0, -0.45, 0.0, 0.0, 0.0, 0.0]  # scene origin in the robot base frame (UR pose vector)
  tactile_noise: true
