# The authors' TransFrag27K release: <dir>/rgb/*.png + <dir>/anno_mask/*.npy (one or many <dir>s).
defaults:
  - transfrag
root: data/TransFrag27K
layout: transfrag27k
