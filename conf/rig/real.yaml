# The real rig of paper section V.A.  Fill in the ??? fields for your cell.
kind: real
arm:
  host: ???                       # UR controller IP, e.g. 192.168.1.10
  tcp_offset: [0.0, 0.0, 0.20, 0.0, 0.0, 0.0]   # flange -> TCP between the AG-95 fingertips (measure)
  observe_joints: ???             # joints of the viewing pose over the table (6 rad)
gripper:
  driver: ag95                    # hardware/grippers.py; the keys below are the AG-95 driver's
  port: ???                       # /dev/ttyUSB0 (RS-485 adapter) or tcp://<robot-ip>:54321 (tool RS-485 URCap)
  unit: 1                         # Modbus id (DH default 1)
  baudrate: 115200                # DH default
  open_raw: 1000                  # raw position of "fully open"
tactile:
  left:
    serial: ???                   # udev ID_SERIAL_SHORT or the code in the name, e.g. 2BG8-0H3X
    name_contains: GelSight Mini
    crop_fraction: 0.142857
    warmup_frames: 10
    reference_frames: 10
  right:
    serial: ???
    name_contains: GelSight Mini
    crop_fraction: 0.142857
    warmup_frames: 10
    reference_frames: 10
camera:
  serial: ???                     # RealSense serial (rs-enumerate-devices)
  width: 640
  height: 480
  fps: 30
calibration: calibration/rig_calibration.yaml   # python -m hardware.cli calibrate-handeye ... writes it
sim: null
