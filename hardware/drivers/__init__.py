"""Real-device drivers.  Vendor libraries (pymodbus, ur_rtde, pyrealsense2) are imported lazily, so
the package imports on machines without them and tests inject fakes at the module boundary."""
