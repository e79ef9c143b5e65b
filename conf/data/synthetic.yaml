# Synthetic tabletop scenes in Cornell's exact format, generated on first use
defaults:
  - cornell
  - _self_
root: outputs/data/synthetic-${data.synthetic.seed}-${data.synthetic.images}
synthetic:
  images: 885
  seed: 0
