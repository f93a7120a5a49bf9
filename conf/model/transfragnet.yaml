# TransFragNet (paper IV.A). Backbone size: swin_{tiny,small,base}_patch4_window7_224
name: transfragnet
backbone: swin_tiny_patch4_window7_224
img_size: ${img_size}
weights: null          # local ImageNet weights file (.safetensors/.bin/.pth); null = random init
fpn_dim: 128
decoder_dims: [32, 16]    # lean decoder; [64, 32] + deform_at fine + torchvision = the first, literal one (transfragnet_full)
deform_impl: grid_sample   # or torchvision (same maths; torchvision's CPU backward is ~3x slower)
deform_at: coarse          # fine: deformable conv after each x2 step (4x the pixels)
backbone_kwargs: null      # extra timm kwargs, e.g. {embed_dim: 24, depths: [1,1,1,1]} for smoke tests
