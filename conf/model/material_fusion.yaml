# Visual-tactile late-fusion material classifier (paper IV.C, fig. 11).
name: material_fusion
variant: fused                # fused | visual | tactile (the ablation; the data module follows it)
backbone: resnet18            # timm name of the visual branch
weights: null                 # local ImageNet weights (.safetensors/.pth, timm or torchvision keys); null = random init
visual_dim: 512               # ResNet-18's final FC replaced by a linear projection to 512
tactile_dim: 128              # tactile CNN: 3 blocks (conv3x3, ReLU, max-pool, BN) -> GAP -> linear 128
tactile_channels: [16, 32, 64]
hidden: [256, 128]            # fused classifier 640 -> 256 -> 128 -> 5
dropout: [0.5, 0.3]
tactile_norm: none            # paper. frame: standardise each GelSight frame per channel in the graph (the
                              # no-contact background varies per sensor draw and swamps the imprint); ONNX-safe
visual_init: null             # staged fusion: load the visual branch from a trained material checkpoint
tactile_init: null            # ... and the tactile branch (e.g. the visual-only and tactile-only runs)
freeze_init: false            # true: loaded branches stay fixed, only the rest (the head) trains
