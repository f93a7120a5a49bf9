# The authors' released network: Swin backbone + plain FPN decoder (train it with loss=bce).
name: reference_fpn
backbone: swin_tiny_patch4_window7_224
img_size: ${img_size}
weights: null
fpn_dim: 128
backbone_kwargs: null
