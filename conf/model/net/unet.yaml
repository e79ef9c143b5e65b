# A small U-Net (three stride levels with skip connections), trained from scratch (backbone=none): the
# dense family's default and the real-Cornell recipes' network. python -m src.train model=dense
defaults:
  - override /backbone@_global_.backbone: none
name: unet
channels: 32       # 32: about 0.84M parameters on RGB
dropout: 0.0
stem_stride: 1     # 2: a strided first convolution, every level at half resolution (a quarter of the FLOPs)
fuse_kernel: 3     # 1: each decoder level mixes its skip connection with a 1x1 convolution (a third fewer FLOPs)
members: 1         # K > 1: K of this network, each from its own initial weights, trained side by side on the same batches (each on its own loss) and averaged as one (their raw maps)
member_batches: shared  # with members > 1: shared (every member on the whole batch) | own (member k trains on the k-th K-th of each batch, as K separate runs would; data.batch_size = K x one network's)
