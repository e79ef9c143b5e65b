# The view: how a network's input is made from an image (src/data/view.py; its pixel work is
# src/data/viewops.py). One node, given whole to the data module (every view it makes: training batches,
# validation, the feature cache) and to the model (saved in its checkpoint as `preprocessing`, which
# evaluate, predict and export read back).
input_size: 224        # the network's input, pixels
crop_size: 300         # the crop of the image it shows, image pixels
crop_center: image     # image: image centre | depth: object found in depth (both label-free) | gt: mean of the ground-truth centres (literature, optimistic)
border: replicate      # outside the image: replicate (the nearest pixel) | constant (black, as rotated crops have)
depth: ${oc.select:depth.placement,blue}   # where depth goes: the depth group's (depth=blue | none | rgbd4 | ...)
