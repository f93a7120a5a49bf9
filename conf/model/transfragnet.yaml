# TransFragNet (paper IV.A). Backbone size: swin_{tiny,small,base}_patch4_window7_224
name: transfragnet
backbone: swin_tiny_patch4_window7_224
img_size: ${img_size}
weights: null          # local ImageNet weights file (.safetensors/.bin/.pth); null = random init
fpn_dim: 128
decoder_dims: [64, 32]
deform_impl: torchvision   # or grid_sample (same maths; for runtimes without ONNX DeformConv)
backbone_kwargs: null      # extra timm kwargs, e.g. {embed_dim: 24, depths: [1,1,1,1]} for smoke tests
