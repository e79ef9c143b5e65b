# GR-ConvNet (Kumra et al., IROS 2020), trained from scratch (no image backbone: backbone=none); RGB-D with
# depth=rgbd4. python -m src.train model=dense model/net=grconvnet depth=rgbd4
defaults:
  - override /backbone@_global_.backbone: none
name: grconvnet
channels: 32       # 32: about 1.9M parameters, as in the paper
dropout: 0.0
members: 1         # K > 1: K of this network, each from its own initial weights, trained side by side on the same batches (each on its own loss) and averaged as one (their raw maps)
member_batches: shared  # with members > 1: shared (every member on the whole batch) | own (member k trains on the k-th K-th of each batch, as K separate runs would; data.batch_size = K x one network's)
