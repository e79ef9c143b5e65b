# A user data set (see examples/my_lab_dataset.py for the format and the class).
# Use: copy this file to conf/data/my_lab.yaml, then
#   python -m src.train data=my_lab data.root=/path/to/my_lab_folder
# (or, without copying: python -m src.train data=cornell data.source=examples.my_lab_dataset.MyLabSource data.root=...).
defaults:
  - cornell            # every other data setting (batches, splits, workers) as for Cornell
  - _self_
source: examples.my_lab_dataset.MyLabSource   # a registered name, or the import path of a GraspSource class
root: ${oc.env:MY_LAB_ROOT,data/my_lab}
source_options:        # keyword arguments of MyLabSource.__init__
  depth_scale: 1.0     # depth files in metres; 0.001 for millimetres
split: image           # image | object (needs objects.csv) | sequential
val_fraction: 0.2
# The view (how much of an image one input shows, where, at what size) is not a data setting but the `view`
# node, which the data and the model share: set it on the command line (view.crop_size=300
# view.crop_center=gt view.input_size=224), or put a conf/view/my_lab.yaml (defaults: [default, _self_] and
# its keys) beside this file and pick it in the defaults list above with
#   - override /view@_global_.view: my_lab
