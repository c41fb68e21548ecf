# sganvo-train: the recipe of the shipped model (sganvo_ros/models/sganvo_lite.pt), the
# `lite` network trained on CPU in about an hour on synthetic drives. It departs from the
# paper's set-up (config/train.yaml) only where a short CPU run needs it; each departure is
# commented and docs/training.md gives the trials behind it.
#   scripts/train_shipped_model.sh renders the drives and runs this config.

model:
  preset: lite           # about a quarter of the paper preset's compute, 416x128, N = 3, L = 2
  overrides: {}

data:
  bags: []               # set by scripts/train_shipped_model.sh (--bags)
  val_bags: []
  val_kitti: []          # --val-kitti: a synthetic drive (poses and depth) of an unused seed
  batch_size: 4
  stride: 1
  shuffle_buffer: 256
  tolerance_s: 0.01
  max_gap_s: 0.5
  topics:
    left_image: /kitti/camera_color_left/image_rect
    right_image: /kitti/camera_color_right/image_rect
    left_info: /kitti/camera_color_left/camera_info
    right_info: /kitti/camera_color_right/camera_info
    ground_truth: /kitti/ground_truth/odom
  augment:               # the paper's augmentations, as in train.yaml
    enabled: true
    jitter_probability: 0.5
    gamma: [0.8, 1.2]
    brightness: [0.7, 1.4]
    colour: [0.8, 1.2]
    rotation_probability: 0.5
    max_rotation_deg: 1.0
    swap_probability: 0.5

optim:
  lr: 5.0e-4             # five times the paper's: an hour of CPU, not 30 epochs of GPU
  critic_lr: 5.0e-4
  betas: [0.9, 0.999]
  lr_decay_factor: 0.5   # the paper's step schedule, over this run's total
  lr_decay_fraction: 0.2
  epochs: 30
  max_iterations: 1400   # about an hour on two CPU cores (2.4 s per iteration)
  critic_steps: 1        # one critic update per window: with alpha = 1e-4 more buys nothing
  grad_clip_norm: 10.0   # a guard for the early iterations at the higher lr
  max_nonfinite_steps: 10

losses:                  # the paper's terms plus the model package's "lite" extras
  alpha: 1.0e-4
  beta: 1.0
  gamma: 0.1
  lambda_d: 10.0
  layer_weights: null
  time_weights: null
  stereo_weight: 1.0
  ssim_weight: 0.85      # SSIM in the photometric errors (Monodepth)
  smoothness_weight: 1.0e-3  # edge-aware disparity smoothness (Monodepth2)
  mask_invalid: true     # out-of-image warps do not count

validation:
  every_epochs: 1
  every_iterations: 200
  max_frames: null
  snippet_length: 5
  best_metric: t_rel
  odometer:              # OdometerConfig of the scored inference path (default: the node's)
    stereo_depth: false  # score the trained network's own depth, not the stereo matcher's

checkpoint:
  interval: 100          # about four minutes of CPU time

logging:
  progress_bar: true
  scalar_interval: 10
  image_interval: 250
  tensorboard: true
  csv: true

seed: 0
device: auto
cpu_threads: null
amp: false
out: runs/sganvo_lite
