# TransFragNet with the first, literal decoder: deformable conv after each x2 step, 64/32 channels,
# torchvision's deform_conv2d. Same parts as the default (lean) decoder, about 3-8x the CPU step.
defaults:
  - transfragnet
decoder_dims: [64, 32]
deform_impl: torchvision
deform_at: fine
