# The paper's contact U-Net: encoder 4 x (two 3x3 conv + BN/ReLU, max-pool), channels 64-128-256-512,
# bottleneck 1024, mirrored decoder with transposed convolutions and skip connections, 1 logit map.
name: tactile_unet
use_difference: ${use_difference}   # 6 input channels (frame, frame - background) instead of 3
channels: [64, 128, 256, 512]
width_mult: 1.0                     # scales every width (0.25 for CPU smoke runs)
bottleneck: true
weights: null                       # optional local safetensors state dict; null = random init
