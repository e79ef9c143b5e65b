# python -m src.predict ckpt=PATH rgb=FILE|DIR|GLOB [depth=FILE|DIR|GLOB] [crop_center=image|point|depth]
# The model and its view come from the checkpoint; see src/predict.py for the pairing rules.
defaults:
  - _self_
  - override hydra/job_logging: stdout

ckpt: ???            # a rectgrasp checkpoint (checkpoints/best.ckpt of a training run)
rgb: null            # RGB image, folder or glob
# depth image (float tiff in m, 16-bit png in mm, .npy), folder or glob; null: Cornell pairing.
# (This folder holds only this command's config, so `depth` here is the depth image; the depth
# placement of training is the checkpoint's.)
depth: null
out: outputs/predict # <stem>_grasp.json and <stem>_grasp.png per image
crop_center: image   # image | point | depth (label-free; gt needs labels)
point: null          # [x, y] in original image pixels, for crop_center=point
depth_scale: 0.001   # integer depth (16-bit png, integer .npy) x this = metres
threads: null        # torch threads; null: torch's default

# no run folder, no .hydra/ or log file: the outputs are only those in `out`
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
