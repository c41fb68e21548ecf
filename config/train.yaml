# sganvo-train: the paper's set-up (SGANVO, Sections III-IV). Every key is listed; an unknown
# key is an error. Command-line flags override these values:
#   sganvo-train --config config/train.yaml --bags data/bags/kitti_0{3,4,5,6,7} \
#       --val-bags data/bags/kitti_09 --out runs/paper
# docs/training.md explains each choice the paper leaves open.

model:
  preset: paper          # 416x128 input, N = 3 frames per window, L = 2 higher layers
  overrides: {}          # any SGANVOConfig field, e.g. {width: 320, height: 96}

data:
  bags: []               # training bags (ROS 2, MCAP or SQLite 3); usually from --bags
  val_bags: []           # held-out bags with ground-truth odometry: t_rel, r_rel, ATE
  val_kitti: []          # KITTI folders with depth_2/, e.g. [{path: data/kitti, sequence: "09"}]
  batch_size: 4          # windows per iteration (per process under torchrun)
  stride: 1              # frames between the starts of consecutive windows
  shuffle_buffer: 256    # windows held for mixing (split over the bags, which interleave
                         # at random per epoch); 0 keeps bag order. ~3.8 MB each at 416x128
  tolerance_s: 0.01      # left/right (and ground-truth) stamp pairing tolerance
  max_gap_s: 0.5         # a longer gap between frames ends a window run
  topics:                # the common kitti2bag converters' names
    left_image: /kitti/camera_color_left/image_rect
    right_image: /kitti/camera_color_right/image_rect
    left_info: /kitti/camera_color_left/camera_info
    right_info: /kitti/camera_color_right/camera_info
    ground_truth: /kitti/ground_truth/odom
  augment:               # the paper's augmentations: colour, rotation, left-right swap
    enabled: true
    jitter_probability: 0.5
    gamma: [0.8, 1.2]
    brightness: [0.7, 1.4]
    colour: [0.8, 1.2]
    rotation_probability: 0.5
    max_rotation_deg: 1.0
    swap_probability: 0.5
    reverse_probability: 0.0   # beyond the paper: play a window backwards (off in the paper's set-up)

optim:
  lr: 1.0e-4             # Adam, generators
  critic_lr: 1.0e-4      # Adam, critics
  betas: [0.9, 0.999]
  lr_decay_factor: 0.5   # "decreased by half for every 1/5 of total iterations"
  lr_decay_fraction: 0.2
  epochs: 30             # "up to 30 epochs"
  max_iterations: null   # a cap on the total (the LR schedule follows the capped total)
  critic_steps: 5        # critic updates per generator update (WGAN-GP's n_critic)
  grad_clip_norm: null   # clip the global gradient norm; null = no clipping
  max_nonfinite_steps: 10  # abort after this many non-finite losses in a row
  frozen: []             # generator parts that keep their weights, e.g. [pose_net]

losses:                  # eq. 7: alpha L_D + beta L_N + gamma L_d, lambda_D in the critic loss
  alpha: 1.0e-4
  beta: 1.0
  gamma: 0.1
  lambda_d: 10.0
  layer_weights: null    # lambda_l per layer (null: 1 for the bottom layer, 0.1 above)
  time_weights: null     # lambda_t per frame of the window (null: all 1)
  stereo_weight: 1.0     # the stereo reconstruction error inside the bottom layer's term
  ssim_weight: 0.0       # extras the paper does not use (see config/train_lite.yaml)
  smoothness_weight: 0.0
  mask_invalid: false

validation:
  every_epochs: 1
  every_iterations: null # also validate every this many iterations
  max_frames: null       # frames per held-out drive (null: all)
  snippet_length: 5      # snippet ATE over 5 frames (SfMLearner's protocol)
  best_metric: network/t_rel  # best.pt keeps the lowest; train_loss when no drive gives it
  reversal_every: 0      # > 0: every k-th pair also backwards (network/reversal_corr)
  odometer:              # OdometerConfig of the scored inference path (default: the node's)
    stereo_depth: false  # score the trained network's own depth, not the stereo matcher's
    network_precision: float32  # the same figures, and best.pt, on every machine

checkpoint:
  interval: 500          # iterations between last.pt writes (all a SIGKILL can lose)

logging:
  progress_bar: true
  scalar_interval: 10    # TensorBoard + scalars.csv
  image_interval: 500    # TensorBoard images: input, reconstruction, error, depth
  tensorboard: true
  csv: true

seed: 0
device: auto             # cuda when there is one, else cpu
cpu_threads: null        # torch threads on CPU (null: torch's default)
amp: false               # bfloat16 autocast, CUDA only
out: runs/sganvo
