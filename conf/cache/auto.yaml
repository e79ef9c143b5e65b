# The frozen-backbone feature cache (docs/tools.md, "The feature cache"): cache=auto | on | off.
mode: auto         # auto: where it applies (frozen backbone, discrete augmentation) | on: error where it cannot | off
dir: outputs/cache
dtype: float16     # float16 | float32 (exactly the online pipeline's features)
batch_size: 64
workers: 1         # DataLoader workers preprocessing views while the backbone runs
