defaults:
  - transfragnet
backbone: swin_base_patch4_window7_224
fpn_dim: 192
