# python -m src.export ckpt=PATH format=torchscript|onnx [out=FILE]
# One self-contained file, preprocessing included: rgb uint8 HxWx3 + depth float HxW (m) + centre (2,)
# -> grasp (x, y, theta, w, h) in image pixels. See src/export.py.
defaults:
  - _self_
  - override hydra/job_logging: stdout

ckpt: ???              # a rectgrasp checkpoint
format: torchscript    # torchscript | onnx (pip install -e ".[onnx]")
out: null              # null: <run>/export/<ckpt name>.pt (.onnx)

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
