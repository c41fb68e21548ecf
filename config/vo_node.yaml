# vo_node parameters: ros2 run sganvo_ros vo_node --ros-args --params-file config/vo_node.yaml
# Every key below is a parameter with the default shown; delete a line to keep its default.
# Parameters are read once at start-up (read-only afterwards); a bad value stops the node with
# one "error:" line naming it, and an unknown (misspelt) key is warned about and ignored.
/**:
  ros__parameters:
    # --- model ---------------------------------------------------------------------------
    checkpoint: ""            # .pt from sganvo-train; "" = the shipped sganvo_ros/models/sganvo_lite.pt
    device: "cpu"             # torch device: cpu, cuda, cuda:1, ...
    torch_threads: 0          # CPU threads for torch; 0 = all cores but one, which is left to
                              # the executor and DDS (more threads starve them on small machines)

    # --- inputs (rectified stereo; names of the common kitti2bag converters) ---------------
    left_image_topic: "/kitti/camera_color_left/image_rect"         # rgb8/bgr8/mono8/rgba8/bgra8
    right_image_topic: "/kitti/camera_color_right/image_rect"
    left_camera_info_topic: "/kitti/camera_color_left/camera_info"  # K of the left camera
    right_camera_info_topic: "/kitti/camera_color_right/camera_info"  # P[0,3] = -fx * baseline
    pairing_tolerance: 0.01   # s: largest left/right stamp difference that still makes a pair
    qos_reliability: "best_effort"  # input QoS: best_effort (sensor data, default) or reliable
    qos_depth: 5              # input QoS history depth
    # Without CameraInfo the node parks the newest pair and waits, unless these are set:
    fallback_intrinsics: [0.0, 0.0, 0.0, 0.0]  # fx, fy, cx, cy at the image size; all four 0 =
                              # wait; anything else needs fx, fy in [1e-3, 1e6] px, cx, cy >= 0
    fallback_baseline: 0.0    # m; 0 = wait for the right CameraInfo, else within [1e-3, 100] m

    # --- frames (REP-105 / REP-103) --------------------------------------------------------
    odom_frame: "odom"        # odometry origin = base_frame at the first image
    base_frame: "base_link"   # child frame of odom and of the Odometry twist
    camera_frame: ""          # left optical frame of depth/image; "" = the left image's frame_id
    base_to_camera_translation: [0.0, 0.0, 0.0]  # T_base_camera translation, m
    base_to_camera_rotation: [-0.5, 0.5, -0.5, 0.5]  # T_base_camera quaternion x, y, z, w:
                              # this default is an optical camera looking along base +x
    publish_tf: true          # broadcast odom -> base_frame (and base -> camera, static); needs
                              # tf2_ros, warns once when it cannot be imported

    # --- odometry --------------------------------------------------------------------------
    reset_every: -1           # zero the recurrent state every k frames; -1 = the model's window
                              # N (the paper), 0 = never. The previous image is kept across a
                              # reset, so the motion between the two frames around it is kept.
    refine_iterations: 20     # Gauss-Newton steps per pyramid level (at most) of the photometric
                              # refinement of each frame's motion under the network's depth;
                              # 0 = the pose network's motion as it is
    refine_levels: 3          # pyramid levels of that refinement
    refine_finest_level: 1    # last level aligned: 1 = half size (10 frames/s on 2 CPU cores),
                              # 0 = full size (about 60 ms more a frame there, a little better)
    stereo_depth: true        # correct the network's depth wherever stereo block matching of the
                              # pair measures disparity (beyond the paper, which uses the right
                              # camera for training only); false = the network's depth alone
    path_max_length: 1000     # poses kept in the path message; 0 = all
    trajectory_file: ""       # KITTI-format camera trajectory for sganvo-eval ("" = none), written
                              # at shutdown (SIGINT or SIGTERM); the 13-number indexed form if
                              # frames were dropped or failed
    # Covariance (diagonal, per frame): these standard deviations, multiplied by
    # max(1, stereo residual / stereo_residual_reference), where the stereo residual is the mean
    # |I_left - I_right warped by the left disparity| (intensities in [0, 1]). The pose
    # covariance is the sum of the per-frame ones since the reset (a random walk).
    step_translation_stddev: 0.05   # m per frame
    step_rotation_stddev: 0.005     # rad per frame
    stereo_residual_reference: 0.1

    # --- depth output (REP-118: 32FC1 metres at the network size) --------------------------
    publish_depth: true       # depth/image and depth/camera_info
    depth_every: 1            # publish depth for every k-th processed frame

    # --- status ----------------------------------------------------------------------------
    status_period: 1.0        # s between ~/status messages (diagnostic_msgs/DiagnosticArray)
    log_period: 10.0          # s between status log lines
    warn_period: 5.0          # s: at most one warning per kind of bad input in this time
