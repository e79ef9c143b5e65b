# Synthetic tabletop scenes in the Jacquard layout (1024 x 1024, perfect + stereo depth, several jaw sizes per
# grasp), generated on first use: `python -m src.data.synthetic --format jacquard` writes the same set.
defaults:
  - jacquard
  - _self_
root: outputs/data/synthetic-jacquard-${data.synthetic.seed}-${data.synthetic.images}
synthetic:
  images: 300          # about 5 MB per view on disk; 82 objects
  seed: 0
  format: jacquard
