# sganvo-train: the recipe of the shipped model (sganvo_ros/models/sganvo_lite.pt), the
# `lite` network trained on two CPU cores on the synthetic drives of
# config/shipped_drives.yaml. It departs from the paper's set-up (config/train.yaml) only
# where a few CPU hours need it; each departure is commented, and docs/training.md gives
# the trials behind it.
#   scripts/train_shipped_model.sh renders the drives and runs this config.

model:
  preset: lite           # about a quarter of the paper preset's compute, 416x128, N = 3, L = 2
  overrides: {}

data:
  bags: []               # set by scripts/train_shipped_model.sh (--bags): 40 drives, 15,751 windows
  val_bags: []
  val_kitti: []          # --val-kitti: the validation drive along KITTI 09 (seed 109)
  batch_size: 4
  stride: 1
  shuffle_buffer: 256
  tolerance_s: 0.01
  max_gap_s: 0.5
  previous_frame: true   # the first step sees a real previous image, as the odometer does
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
    reverse_probability: 0.0   # beyond the paper: play a window backwards (docs/model.md)

optim:
  lr: 2.0e-4             # twice the paper's; 5e-4 kills the pose network (docs/training.md)
  critic_lr: 2.0e-4
  betas: [0.9, 0.999]
  lr_decay_factor: 0.5   # the paper's step schedule, halved every 500 iterations here
  lr_decay_fraction: 0.4
  epochs: 30
  max_iterations: 1250   # 5,000 windows, a third of an epoch: about two hours on two cores
  critic_steps: 1        # one critic update per window: with alpha = 1e-4 more buys nothing
  grad_clip_norm: 10.0   # a guard for the early iterations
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
  upsample_scales: false
  detach_layer_targets: true  # A^l cannot chase A_hat^l to zero (docs/model.md)
  depth_distillation_weight: 0.5  # self-distillation: the stereo matcher's disparities
  pose_distillation_weight: 0.1   # and the refined motions (sganvo_ros/train/teacher.py)
  rotation_weight: 100.0  # the paper's increased weight of rotational data

validation:
  every_epochs: 100      # an epoch is longer than the run: validate by iterations
  every_iterations: 100
  max_frames: 200        # 200 frames (about 190 m) of the validation drive
  snippet_length: 5
  best_metric: network/t_rel  # the network alone picks best.pt, not the refinement
  reversal_every: 0      # > 0: every k-th pair also backwards (network/reversal_corr)
  odometer:              # OdometerConfig of the scored odometer (default: the node's)
    stereo_depth: false  # score the trained network's own depth, not the stereo matcher's
    network_precision: float32  # the same figures, and best.pt, on every machine

checkpoint:
  interval: 100          # about six minutes of CPU time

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
init: null
