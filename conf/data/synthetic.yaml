# Synthetic tabletop scenes in Cornell's exact format: the registered source `synthetic` generates them at
# data.root on first use (src/data/synthetic/; atomically, under a lock), then reads them as Cornell.
defaults:
  - cornell
  - override /view@_global_.view: synthetic   # 400 px around the frame's centre, where the objects stand (conf/view/synthetic.yaml)
  - _self_
source: synthetic
root: outputs/data/synthetic-${data.source_options.seed}-${data.source_options.images}
source_options:
  images: 885
  seed: 0
