"""The paper's figures, once, as data.

Hosseini, Masouleh and Kalhor, *Improving the Successful Robotic Grasp
Detection Using Convolutional Neural Networks*, ICSPIS 2020. Everything that
states what the paper did or measured reads it from here: the report (its
Table II and III beside ours, the claimed gains, the protocol a row departs
from), ``conf/experiment/paper.yaml`` (through the ``${paper:KEY}`` resolver
of :func:`src.utils.register_resolvers`), ``src/bench/`` and the tests.

Settings use the run record's names (:data:`src.record.SETTINGS`), so a row
of the report can be compared with them key by key. The augmentation's angles
and zoom factors themselves are :data:`src.data.transforms.PAPER_ANGLES` and
``PAPER_ZOOMS``; here is only their count.

Plain data on purpose: importing it costs nothing (it imports only :mod:`src.errors`).
"""

from __future__ import annotations

from .errors import ConfigError

CITATION = ("Hosseini, Masouleh, Kalhor: Improving the Successful Robotic Grasp Detection Using "
            "Convolutional Neural Networks, ICSPIS 2020")

#: Table II: min, mean, max detection accuracy (%) per frozen ImageNet backbone
TABLE2: dict[str, tuple[float, float, float]] = {
    "alexnet": (79.6, 84.5, 88.7),
    "vgg19_bn": (78.9, 82.4, 86.7),
    "resnet50": (52.8, 54.6, 56.9),
}
#: the backbones' names as the paper prints them
BACKBONE_NAMES = {"alexnet": "AlexNet", "vgg19_bn": "VGG19-BN", "resnet50": "ResNet50"}
#: the paper's backbone: the best mean of Table II (AlexNet)
BACKBONE = max(TABLE2, key=lambda b: TABLE2[b][1])

#: Table III: detection accuracy (%) on Cornell of the baselines and of the paper, as published
TABLE3: list[tuple[str, float]] = [
    ("Jiang et al.", 60.5),
    ("Lenz et al.", 73.9),
    ("Redmon et al.", 84.4),
    ("Kumra et al.", 84.76),
    ("Wang et al.", 85.3),
    ("Hosseini et al. (improved method, the paper)", 88.7),
]

#: the split: the first images in data set order train, the last ``val_fraction`` validate; no test part
SPLIT = {"split": "sequential", "val_fraction": 0.1, "test_fraction": 0.0}

#: the settings of the paper's pipeline (any Table II backbone, either crop protocol)
PIPELINE = {
    "depth": "blue",                # depth replaces the blue channel (Sec. III-B)
    "output_norm": True,            # Eq. 6
    "augmentation": "rotate_zoom",  # ROTATIONS x ZOOMS (Sec. III-C)
    "angle": "sincos",              # (sin t, cos t)
    "out_activation": "tanh",
    "bn": "eval",                   # a frozen backbone keeps its ImageNet statistics
    "pool": "native",
    "freeze": True,
    "split": SPLIT["split"],
    "folds": 1,                     # one split, no cross-validation
}
#: the crop of the paper's inputs: around the mean of the ground-truth centres, as in the literature
CROP_CENTER = "gt"

#: the training protocol (Table I): epochs of batches of views, the optimiser and its learning rate
MAX_EPOCHS, BATCHES_PER_EPOCH, BATCH_SIZE = 25, 100, 128
LR, OPTIMIZER = 5e-4, "adam"
#: the same in the run record's setting names; a report row that departs from it says so
TRAINING = {"pretrained": True, "max_epochs": MAX_EPOCHS, "batches_per_epoch": BATCHES_PER_EPOCH,
            "batch_size": BATCH_SIZE, "lr": LR}
#: the augmentation set's size (Sec. III-C): every training image in each rotation at each zoom
ROTATIONS, ZOOMS = 8, 6

#: what ``${paper:KEY}`` serves to the configs: the training protocol and the split
PROTOCOL = {**TRAINING, **SPLIT, "optimizer": OPTIMIZER, "rotations": ROTATIONS, "zooms": ZOOMS}

#: the gain (percentage points) the paper claims for its three improvements together
IMPROVEMENTS_GAIN_PP = 4.3
#: the paper's figures for single improvements, percentage points, as stated
DEPTH_GAIN_PP = "+5 to +6"              # depth in the blue channel against RGB
OUTPUT_NORM_GAIN_PP = "> +30"           # Eq. 6 output normalisation (with its Tanh output)


def protocol(key: str):
    """``PROTOCOL[key]``; an unknown key names the known ones (the ``${paper:KEY}`` resolver)."""
    try:
        return PROTOCOL[key]
    except KeyError:
        raise ConfigError(f"${{paper:{key}}}: the paper's protocol has no {key!r}; "
                          f"known: {', '.join(PROTOCOL)}") from None


# --------------------------------------------------------------------------
# The field's published Cornell figures, for scale beside the real-data benchmark
# --------------------------------------------------------------------------

#: the field's protocol for these figures: 5-fold cross-validation split image-wise (IW) and object-wise
#: (OW), the rectangle metric of Jiang et al. (IoU > 25 %, angle < 30 degrees), one prediction per image,
#: the input cropped around the labelled grasps (GT-centred); what each method was given as input
ANCHOR_PROTOCOL = ("5-fold cross-validation, image-wise (IW) and object-wise (OW); rectangle metric "
                   "(IoU > 25 %, angle < 30 degrees), top-1; the crop placed by the labels (GT-centred)")
#: (method, venue, input, image-wise %, object-wise %), as each paper publishes them
CORNELL_ANCHORS: list[tuple[str, str, str, float, float]] = [
    ("Lenz et al.", "IJRR 2015", "RGB-D", 73.9, 75.6),
    ("Redmon & Angelova", "ICRA 2015", "RGB-D", 88.0, 87.1),
    ("Kumra & Kanan", "IROS 2017", "RGB-D", 89.21, 88.96),
    ("Kumra et al., GR-ConvNet", "IROS 2020", "RGB-D", 97.7, 96.6),
]
