# A user data set (see examples/my_lab_dataset.py for the format and the class).
# Use: copy this file to conf/data/my_lab.yaml, then
#   python -m src.train data=my_lab data.root=/path/to/my_lab_folder
# (or, without copying: python -m src.train data.source=examples.my_lab_dataset.MyLabSource data.root=...).
defaults:
  - cornell            # every other data setting (batches, splits, workers) as for Cornell
  - _self_
source: examples.my_lab_dataset.MyLabSource   # a registered name, or the import path of a GraspSource class
root: ${oc.env:MY_LAB_ROOT,data/my_lab}
source_options:        # keyword arguments of MyLabSource.__init__
  depth_scale: 1.0     # depth files in metres; 0.001 for millimetres
split: image           # image | object (needs objects.csv) | sequential
val_fraction: 0.2
crop_size: 300         # pixels of the image around the grasps' centre that one view shows
crop_center: gt
input_size: 224
