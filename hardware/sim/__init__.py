"""The simulated rig: the same interfaces as the real drivers, backed by kinematics, the GelSight
simulator and pre-rendered dataset images (no bpy / torch needed)."""
