# The Jacquard Grasp Dataset (Depierre et al., IROS 2018): 54k simulated 1024 x 1024 views of 11k objects.
# See docs/data.md, "Jacquard". data.root (or $JACQUARD_ROOT) is the folder holding the Jacquard_Dataset_N/ parts,
# the <hash>/ object folders themselves, or the published Samples/ subset: all are found by *_grasps.txt.
defaults:
  - cornell
  - override /view@_global_.view: jacquard   # the whole 1024 x 1024 image (conf/view/jacquard.yaml)
  - _self_
source: jacquard
root: ${oc.env:JACQUARD_ROOT,data/jacquard}
source_options:
  depth_kind: perfect  # perfect: the rendered depth | stereo: simulated stereo matching (noisier, holes inpainted)
# The protocol of the Jacquard literature (GG-CNN, GR-ConvNet) trains on the first 90 % of the sorted file list
# and tests on the last 10 %; that list is grouped by object folder, so it is (nearly) an object-wise split.
# split=object makes it exactly object-wise (the object id is the folder hash: no object on both sides);
# split=image is the image-wise variant some papers also report; sequential takes the names in (hash, view)
# order, close to the literature's file order.
split: object
val_fraction: 0.1
# The literature resizes the whole 1024 x 1024 image to the network input (GR-ConvNet: 224): the defaults list
# picks conf/view/jacquard.yaml, the full image around its centre. A tighter view (e.g. view.crop_size=600
# view.crop_center=gt) shows the object larger.
