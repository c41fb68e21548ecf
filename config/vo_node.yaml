# vo_node parameters: ros2 run sganvo_ros vo_node --ros-args --params-file config/vo_node.yaml
# Every key below is a parameter with the default shown, except the four input topics, which
# this file maps to the KITTI bag names; delete a line to keep its default.
# A bad value stops the node with one "error:" line naming it, and an unknown (misspelt) key
# is warned about and ignored. Keys marked [live] can be set while the node runs
# (ros2 param set /vo_node depth_every 5); a value out of its [range] or of the wrong type
# is refused with the reason. The others are read-only after start-up.
/**:
  ros__parameters:
    # --- model ---------------------------------------------------------------------------
    checkpoint: ""            # .pt from sganvo-train, or a shipped model by name: "" or lite =
                              # sganvo_lite.pt (KITTI-shaped), robot = sganvo_robot.pt (fine-tuned
                              # through low, narrow robot stereo cameras: ZED, RealSense, OAK-D)
    device: "cpu"             # torch device: cpu, cuda, cuda:1, ...
    network_precision: auto   # the network's arithmetic: float32, bfloat16 (its convolutions
                              # faster on a CPU with AVX-512 BF16 or AMX, slower elsewhere),
                              # or auto: bfloat16 on such a CPU, float32 elsewhere; the stereo
                              # depth and the alignment stay float32 (README, Speed and memory)
    torch_threads: 0          # [0, 1024] CPU threads for torch and OpenCV; 0 = all cores but one, which is
                              # left to the executor and DDS (more starve them on small machines)

    # --- inputs (rectified stereo) ---------------------------------------------------------
    # The defaults are relative, rtabmap's names: left/image_rect, right/image_rect,
    # left/camera_info, right/camera_info (a namespace or --remap moves them). Here they are
    # the names of the common kitti2bag converters, which sganvo-kitti2bag writes. For a bag
    # of KITTI's grayscale set (sganvo-kitti2bag --cameras gray) use camera_gray_left and
    # camera_gray_right in place of camera_color_left and camera_color_right.
    left_image_topic: "/kitti/camera_color_left/image_rect"         # rgb8/bgr8/mono8/rgba8/bgra8
    right_image_topic: "/kitti/camera_color_right/image_rect"
    left_camera_info_topic: "/kitti/camera_color_left/camera_info"  # K of the left camera
    right_camera_info_topic: "/kitti/camera_color_right/camera_info"  # P[0,3] = -fx * baseline
    pairing_tolerance: 0.01   # [live, 0..1 s] largest left/right stamp difference of a pair
    waiting_pairs: 2          # [1..100] stereo pairs that may wait for the odometer: a frame
                              # slower than the camera's period delays the next instead of
                              # losing it. A full mailbox drops the oldest (dropped_busy);
                              # 1 = only the newest, the least latency, a loss per slow frame
    pipelined_network: true   # run the network of the next pair in a thread of its own while
                              # this one is aligned, and each pair's stereo matching beside its
                              # network: on two cores a faster camera is kept up with and each
                              # frame is done sooner, for the same trajectory (false: one pair
                              # at a time, one thread)
    qos_reliability: "best_effort"  # input QoS: best_effort (sensor data, default) or reliable
    qos_depth: 5              # [1, 1000] input QoS history depth
    # Without CameraInfo the node parks the newest pair and waits, unless these are set [live]:
    fallback_intrinsics: [0.0, 0.0, 0.0, 0.0]  # fx, fy, cx, cy at the image size; all four 0 =
                              # wait; anything else needs fx, fy in [1e-3, 1e6] px, cx, cy >= 0
    fallback_baseline: 0.0    # m; 0 = wait for the right CameraInfo, else within [1e-3, 100] m

    # --- frames (REP-105 / REP-103) --------------------------------------------------------
    odom_frame: "odom"        # odometry origin = base_frame at the first image
    base_frame: "base_link"   # child frame of odom and of the Odometry twist
    camera_frame: ""          # left optical frame of depth/image; "" = the left image's frame_id
    # The camera mount T_base_camera: looked up in TF (base_frame -> the camera frame, as a
    # URDF's robot_state_publisher gives it) at the first frame; these parameters are the
    # fallback when TF has none within camera_tf_timeout, or tf2_ros is missing.
    base_to_camera_translation: [0.0, 0.0, 0.0]  # T_base_camera translation, m
    base_to_camera_rotation: [-0.5, 0.5, -0.5, 0.5]  # T_base_camera quaternion x, y, z, w:
                              # this default is an optical camera looking along base +x
    publish_tf: true          # broadcast odom -> base_frame at each left image stamp; needs
                              # tf2_ros, warns once when it cannot be imported
    publish_camera_tf: false  # broadcast base_frame -> camera (static) from base_to_camera_*,
                              # and look nothing up; off, so a URDF's camera keeps one parent
    camera_tf_timeout: 0.2    # [0, 10] s to wait for base -> camera in TF at the first frame

    # --- odometry --------------------------------------------------------------------------
    reset_every: -1           # [>= -1] zero the recurrent state every k frames; -1 = the window
                              # N (the paper), 0 = never. The previous image is kept across a
                              # reset, so the motion between the two frames around it is kept.
    refine_iterations: 20     # [live, 0..1000] Gauss-Newton steps per level (at most) of the
                              # photometric refinement of each frame's motion under the
                              # network's depth; 0 = the pose network's motion as it is
    refine_levels: 3          # [live, 1..8] pyramid levels of that refinement
    refine_finest_level: 0    # [live, 0..refine_levels - 1] last level aligned: 0 = full size,
                              # 1 = half size (5 to 8 ms less a frame on 2 CPU cores, and
                              # less accurate)
    refine_full_size_iterations: 2  # [live, -1..1000] Gauss-Newton steps at full size, after
                              # the coarser levels; -1 = refine_iterations. Two are as accurate
                              # as twenty there (docs/odometer_accuracy.md)
    stereo_matcher: auto      # [live] auto, block or semi-global. auto: block matching on a
                              # wide pair (fx * baseline >= 60 px m at the network size, as
                              # KITTI's 130), where it gives the better motion; semi-global on
                              # a narrow one (a ZED's 30), for the better depth image. Through
                              # pixels that integrate the light, block drifts less on a narrow
                              # pair too, for a worse depth image (docs/odometer_accuracy.md)
    alignment_matcher: auto   # [live] auto, block, semi-global or same (the depth image's,
                              # the default before): the matcher whose matches the alignment
                              # aligns under. auto: block, but the depth image's for a camera
                              # narrower than the network (its enlarged image). block drifts
                              # 1.4 to 6 times less than semi-global through a narrow pair of
                              # pixels that integrate the light, while semi-global matching
                              # keeps the depth image (docs/odometer_accuracy.md)
    stereo_subpixel_iterations: 1  # [live, 0..10] Gauss-Newton steps that refine each stereo
                              # match below a pixel on the pair itself; 0 = the matcher's own
                              # interpolation, whose bias made every step about 0.6 % short
    stereo_subpixel_slope: auto  # [live] let that fit's disparity change down its window, as
                              # on a floor: always, never, or auto (on a narrow pair, where it
                              # took the robot rigs' ATE down on every comparison drive; through
                              # KITTI's rig it was mixed: docs/odometer_accuracy.md)
    stereo_prior_noise: 0.15  # [live, 0..10] the depth image averages each stereo match with
                              # the network scaled by the matches nearby, by their inverse
                              # variances: a match's 0.5 px against this fraction of the scaled
                              # network's disparity. Far points of a narrow pair then lean on
                              # the network; 0 = the matches as measured. The motion aligns
                              # under the matches alone and does not change
    ground_floor: true        # [live] below the horizon of the ground fitted to the stereo
                              # matches, hold the depth image at or before the ground where
                              # the match cannot be trusted: unmatched pixels and matches in
                              # textureless patches (a road or floor a narrow pair barely
                              # matches). Textured matches beyond it (a kerb down) keep theirs;
                              # the motion does not change (docs/odometer_accuracy.md)
    ground_floor_texture: 2.0 # [live, 0..255] the rms horizontal gradient (grey levels a px)
                              # under which a match does not count against the floor; 0 =
                              # unmatched pixels only
    ground_floor_alignment: true # [live] hold the alignment's untrusted semi-global
                              # matches at the ground too (with ground_floor, on the
                              # network's view: align_width 0): a narrow pair drifts less,
                              # since its matches on a textureless floor are biased far
                              # (docs/odometer_accuracy.md)
    try_last_motion: true     # [live] the refinement may start from the last frame's motion
                              # where it explains the images better than the network's
    refine_on_measured: true  # [live] align under the pixels stereo measured alone, not under
                              # the network's fill between them
    alignment_directions: auto # [live] forward, both or auto. both: align the previous frame
                              # to the current one too, under the previous frame's depth, and
                              # take the mean of the two motions (half the depth noise's share
                              # of the error, for a second alignment's time); auto: both on a
                              # narrow pair (fx * baseline < 60 px m at the network size, as
                              # stereo_matcher auto decides), forward on a wide one
    keyframe_max_flow_px: 2.0 # [live, >= 0] align each frame against a keyframe, not the frame
                              # before it, until the mean optical flow from the keyframe passes
                              # this many pixels (at the network's 416 width): a robot that
                              # waits or creeps adds no drift; 0 = always the previous frame
    refine_depth_noise_px: -1.0 # [live, -1 or >= 0] disparity noise (px) the alignment's
                              # pixel weights assume: pixels whose depth noise moves their
                              # residual most pull less; -1 = auto (0.05 on a narrow pair such
                              # as a ZED, RealSense or OAK-D, off on a wide one); 0 = off
    refine_occlusion_px: -1.0 # [live, -1 or >= 0] leave out of the alignment each point that
                              # lands where the other image's stereo depth is nearer by more
                              # than this disparity (px): the background a nearer object
                              # uncovers. -1 = auto (1 px on a narrow pair such as a ZED,
                              # RealSense or OAK-D, off on a wide one, where it adds drift);
                              # 0 = off
    slow_blur_px: 1.0         # [live, 0..10] while the keyframe carries the frames (a robot
                              # that creeps), blur both images by this Gaussian sigma (px at
                              # 416 wide) before the alignment: across a fraction of a pixel of
                              # flow the warp's interpolation biases each step short; 0 = off
    align_width: 0            # [0..] stereo matching and the motion alignment at this width:
                              # 0 = the network's input (416); wider = the same crop of the
                              # camera image at up to this width (more accurate on big images
                              # and narrow pairs, and slower: README, Comparison)
    input_fit: crop           # an image whose shape differs from the network's (416x128): crop
                              # (the centred band of the network's aspect, then a resize; square
                              # pixels stay square) or stretch (a plain resize)
    stereo_depth: true        # [live] correct the network's depth wherever stereo matching of the
                              # pair measures disparity (beyond the paper, which uses the right
                              # camera for training only); false = the network's depth alone
    path_max_length: 1000     # [live, >= 0] poses kept in the path message; 0 = all
    trajectory_file: ""       # KITTI-format camera trajectory for sganvo-eval ("" = none), written
                              # at shutdown (SIGINT or SIGTERM); the 13-number indexed form if
                              # frames were dropped or failed
    # Covariance [live]. A refined frame's step covariance is the photometric alignment's
    # sigma^2 H^-1 times covariance_scale, plus what a disparity noise of
    # covariance_disparity_stddev_px at each pixel of the stereo depth does to the motion
    # (sigma_d^2 / (fx b)^2 H^-1 S H^-1: it grows as the rig's fx x baseline shrinks and
    # vanishes for a still camera), plus what one disparity offset of
    # covariance_disparity_offset_px shared by every pixel does (it scales the step's
    # length, and barely turns it), plus covariance_decorrelation times each axis's own
    # variance (it caps the correlations between axes at 1 / (1 + that)). The last three are
    # -1: the values fitted for the stereo matcher in use (block matching on KITTI's rig,
    # semi-global on robot rigs), so that the normalised error (NEES) is about 1
    # (bench/covariance_consistency.py). Published on the base: the pose's in odom, the
    # twist's in base_frame (REP-105). A frame without a kept refinement falls back to the
    # fixed deviations below, multiplied by max(1, stereo residual / stereo_residual_reference)
    # (the mean |I_left - I_right warped|, intensities in [0, 1]).
    covariance_scale: 0.512               # [1e-6, 1e6]
    covariance_disparity_stddev_px: -1.0  # [-1, 100]; -1 = the matcher's
    covariance_disparity_offset_px: -1.0  # [-1, 100]; -1 = the matcher's
    covariance_decorrelation: -1.0        # [-1, 10]; -1 = the matcher's
    # The covariance gain [live]: through a narrow pair, where each step is aligned both ways,
    # the running median of how far the two directions disagree (normalised by their
    # covariances) over covariance_gain_reference, the median on the calibration drives,
    # multiplies a refined step's covariance when it is above 1: a camera whose stereo
    # matches err more than the calibration's is reported as such (0 = off).
    covariance_gain_reference: 0.918      # [0, 1e6]
    covariance_gain_window: 100           # [1, 100000] frames aligned both ways
    # The gap [live]: a frame whose two directions disagree beyond this (the 99 % point of
    # chi-square, in the same units) takes a quarter of their gap's outer product into its
    # covariance: the half gap the midpoint carries (0 = off).
    covariance_gap_threshold: 2.802       # [0, 1e6]
    step_translation_stddev: 0.05   # [1e-6, 100] m per frame, fallback
    step_rotation_stddev: 0.005     # [1e-6, 10] rad per frame, fallback
    stereo_residual_reference: 0.1  # [1e-6, 1]
    # Lost tracking [live]: a frame no motion explains is published as the held pose with a
    # covariance of 1e9 (unknown to a filter), and leaves path, trajectory, depth and TF out;
    # its motion does not enter the pose chain and the next frame is measured against the last
    # tracked one, so tracking comes back by itself (or at ~/reset). A tracked frame's residuals
    # stay far below these (about 0.01 on clean images; a brightness jump gives 0.35).
    lost_stereo_residual: 0.3       # [1e-3, 1] mean |I_left - I_right warped|; 1 = never
    lost_photometric_residual: 0.2  # [1e-3, 1] mean |I_t - I_t-1 warped| after the refinement
    lost_cost_growth: 2.0           # [>= 1] refinement diverged: it ended above this x its start

    # --- depth output (REP-118: 32FC1 metres at the network size) --------------------------
    publish_depth: true       # [live] depth/image and depth/camera_info
    depth_every: 1            # [live, >= 1] publish depth for every k-th processed frame

    # --- status ----------------------------------------------------------------------------
    status_period: 1.0        # [0.01, 3600] s between /diagnostics messages (DiagnosticArray)
    log_period: 10.0          # [live, 0.01..86400] s between status log lines
    warn_period: 5.0          # [live, 0..3600] s: at most one warning per kind of bad input
    # /diagnostics levels [live]: ERROR for 10 s after an internal error; WARN while pairs wait
    # for CameraInfo, while tracking is lost, for 10 s after a failed frame, and past these:
    stale_input_s: 1.0        # [0.01, 3600] s without a stereo pair (from the start: none yet)
    warn_drop_rate: 0.5       # [0, 1] share of the last 10 s of input dropped; 1 = never
    warn_stereo_residual: 0.2 # [1e-3, 1] stereo residual of the last frame
