name: plain_seg
backbone: efficientnet_b0
img_size: ${img_size}
weights: null
decoder_dim: 64
backbone_kwargs: null
