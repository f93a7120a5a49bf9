defaults:
  - transfragnet
backbone: swin_small_patch4_window7_224
