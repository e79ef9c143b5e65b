# Synthetic tabletop scenes in the Jacquard layout (1024 x 1024, perfect + stereo depth, several jaw sizes per
# grasp), generated on first use by the registered source `synthetic_jacquard`;
# `python -m src.data.synthetic --format jacquard` writes the same set.
defaults:
  - jacquard
  - _self_
source: synthetic_jacquard
root: outputs/data/synthetic-jacquard-${data.source_options.seed}-${data.source_options.images}
source_options:
  images: 300          # about 5 MB per view on disk; 82 objects
  seed: 0
  depth_kind: perfect
