"""Rig calibration: hand-eye (camera -> flange) from a board with cv2.calibrateHandEye,
sensor -> finger for each GelSight Mini, all stored in ONE file (hardware.calibration.store)."""
