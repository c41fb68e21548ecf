# The synthetic drives behind the robot-camera model (sganvo_ros/models/sganvo_robot.pt):
# the shipped model fine-tuned through the low, narrow stereo cameras of sganvo-synth's rig
# presets (scripts/finetune_robot_model.sh renders them at each camera's own size). The
# KITTI-shaped model reads depth partly from how far below the horizon the road lies, and
# through a camera 0.3 to 0.5 m above it, with another focal length and baseline, its depth
# comes out short by a factor of two to four (README, "Cameras of any shape").
# Seeds 6000-6199 belong to this list alone; the held-out drives are bench/compare.py's
# rig_* and rig_*_b (seeds 909 and 5201), which no drive here uses.

train:
  # Each camera on random paths, a stretch of a real KITTI path, and a slow or turning drive.
  - {name: zr0, rig: zed, frames: 200, seed: 6000}
  - {name: zr1, rig: zed, frames: 200, seed: 6001}
  - {name: zk0, rig: zed, trajectory: "00", start: 500, frames: 200, seed: 6002}
  - {name: zg0, rig: zed, profile: stop_and_go, frames: 200, seed: 6003}
  - {name: dr0, rig: realsense_d435, frames: 200, seed: 6010}
  - {name: dr1, rig: realsense_d435, frames: 200, seed: 6011}
  - {name: dk0, rig: realsense_d435, trajectory: "05", start: 500, frames: 200, seed: 6012}
  - {name: ds0, rig: realsense_d435, profile: slow_start, frames: 200, seed: 6013}
  - {name: or0, rig: oak_d, frames: 200, seed: 6020}
  - {name: or1, rig: oak_d, frames: 200, seed: 6021}
  - {name: ok0, rig: oak_d, trajectory: "07", start: 300, frames: 200, seed: 6022}
  - {name: ot0, rig: oak_d, profile: sharp_turns, frames: 200, seed: 6023}

validation:
  # Scored during training (network alone); best.pt is the lowest pooled t_rel.
  - {name: zv0, rig: zed, frames: 150, seed: 6100}
  - {name: dv0, rig: realsense_d435, frames: 150, seed: 6110}
  - {name: ov0, rig: oak_d, frames: 150, seed: 6120}

test: []
