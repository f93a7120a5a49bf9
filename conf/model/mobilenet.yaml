name: plain_seg
backbone: mobilenetv3_large_100
img_size: ${img_size}
weights: null
decoder_dim: 64
backbone_kwargs: null
