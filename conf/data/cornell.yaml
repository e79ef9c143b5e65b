# The Cornell Grasp Dataset (see docs/data.md, "Getting the Cornell data set"); src.train builds the data module
# from this node (_target_), adding the view (the `view` node, conf/view/), the augmentation, seed and eval
# settings.
_target_: src.data.datamodule.GraspDataModule
source: cornell
root: ${oc.env:CORNELL_ROOT,data/cornell}
split: sequential      # sequential (paper) | image | object
val_fraction: 0.1
test_fraction: 0.0
folds: 1               # k > 1: k-fold cross-validation, validating on fold `fold`
fold: 0
split_seed: null       # the image / object split's seed; null: the run's seed=. Fix it to train seeds 0,1,2 on one split
batch_size: 128
batches_per_epoch: 100
val_batch_size: 64
num_workers: 0         # DataLoader workers for online preprocessing
prefetch: auto         # with no workers: training batches made this many steps ahead in a thread (0: off; auto: 2, or 0 on AVX-512 CPUs)
decode_workers: 2      # threads decoding images at setup
in_memory: auto        # keep decoded images in memory: auto (unless over half the free memory) | true | false
max_images: null       # use only the first N usable images (quick tests)
source_options: {}     # keyword arguments of the source's class
