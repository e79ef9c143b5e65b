# python -m src.predict ckpt=PATH rgb=FILE|DIR|GLOB|watch:DIR|video:N [depth=FILE|DIR|GLOB]
#                       [crop_center=image|point|depth] [camera=cam.yaml depth_kind=z|euclidean]
# The model and its view come from the checkpoint; see src/predict.py for the pairing rules, src/stream.py for
# the streaming sources and src/camera.py for the camera-frame grasp.
defaults:
  - _self_
  - override hydra/job_logging: stdout

ckpt: ???            # a rectgrasp checkpoint (checkpoints/best.ckpt of a training run)
# RGB image, folder or glob; watch:DIR|GLOB reads a folder as it fills; video:N (device) or video:PATH|URL
# reads RGB frames through OpenCV (only for checkpoints with depth placement none)
rgb: null
# depth image (float tiff in m, 16-bit png in mm, .npy), folder or glob; null: Cornell pairing.
# (This folder holds only this command's config, so `depth` here is the depth image; the depth
# placement of training is the checkpoint's.)
depth: null
out: outputs/predict # <stem>_grasp.json and <stem>_grasp.png per image
overlay: true        # false: the JSON only (faster when streaming)
crop_center: image   # image | point | depth (label-free; gt needs labels)
point: null          # [x, y] in original image pixels, for crop_center=point
depth_scale: 0.001   # integer depth (16-bit png, integer .npy) x this = metres
threads: null        # torch threads; null: torch's default

# Camera-frame grasps (metres, OpenCV/ROS optical frame: x right, y down, z forward): give the intrinsics as
# camera=cam.yaml (YAML or JSON with ROS camera_info fields K, width, height) or as camera.fx/fy/cx/cy.
camera:
  file: null
  fx: null
  fy: null
  cx: null
  cy: null
  width: null        # with fx..cy: the image size they are for (checked when given)
  height: null
# what the depth image holds: z (distance along the optical axis: ROS depth images, RealSense, Kinect) or
# euclidean (distance from the camera: Cornell's depth made from its point clouds, the synthetic set)
depth_kind: z
depth_region: 0.5    # a rectangle's depth: median over the central depth_region of its opening x its jaw

# Streaming (rgb=watch:... or video:...): stop after max_frames frames or idle_timeout seconds without a new
# one (null: only on Ctrl-C); poll: seconds between looks at the folder
max_frames: null
idle_timeout: null
poll: 0.05
# watch: a pair is read once unchanged for watch_settle seconds and whole (a PNG's IEND, a JPEG's end marker,
# a .npy's length); one that fails to decode is retried as it changes, and reported after
# watch_complete_timeout seconds without a change
watch_settle: 0.2
watch_complete_timeout: 3.0

# no run folder, no .hydra/ or log file: the outputs are only those in `out`
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
