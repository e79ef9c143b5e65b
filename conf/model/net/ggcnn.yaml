# GG-CNN (Morrison et al., RSS 2018): about 62k parameters, trained from scratch (backbone=none); depth
# alone with depth=only1. python -m src.train model=dense model/net=ggcnn depth=only1
defaults:
  - override /backbone@_global_.backbone: none
name: ggcnn
members: 1         # K > 1: K of this network, each from its own initial weights, trained side by side on the same batches (each on its own loss) and averaged as one (their raw maps)
member_batches: shared  # with members > 1: shared (every member on the whole batch) | own (member k trains on the k-th K-th of each batch, as K separate runs would; data.batch_size = K x one network's)
