# The synthetic drives behind the shipped model (scripts/render_drives.py renders them).
# Each drive follows `frames` poses of a real KITTI trajectory from pose `start` (rebased to
# the origin), or is a random drive when `trajectory` is absent, through a world built from
# its own `seed`. No two drives share a seed, and the held-out drives (validation, test)
# follow paths (KITTI 09 and 10, and random ones) that no training drive follows.
#   sganvo-synth --out DATA/kitti --sequence NAME --trajectory POSES/TRAJECTORY.txt \
#       --start START --frames FRAMES --seed SEED

train:
  # Stretches of the real KITTI trajectories 00-08: city, residential, country, highway (01).
  - {name: k00a, trajectory: "00", start: 0, frames: 400, seed: 2000}
  - {name: k00b, trajectory: "00", start: 1000, frames: 400, seed: 2001}
  - {name: k00c, trajectory: "00", start: 2000, frames: 400, seed: 2002}
  - {name: k00d, trajectory: "00", start: 3000, frames: 400, seed: 2003}
  - {name: k00e, trajectory: "00", start: 4000, frames: 400, seed: 2004}
  - {name: k01a, trajectory: "01", start: 0, frames: 400, seed: 2010}
  - {name: k01b, trajectory: "01", start: 600, frames: 400, seed: 2011}
  - {name: k02a, trajectory: "02", start: 0, frames: 400, seed: 2020}
  - {name: k02b, trajectory: "02", start: 1000, frames: 400, seed: 2021}
  - {name: k02c, trajectory: "02", start: 2000, frames: 400, seed: 2022}
  - {name: k02d, trajectory: "02", start: 3000, frames: 400, seed: 2023}
  - {name: k02e, trajectory: "02", start: 4000, frames: 400, seed: 2024}
  - {name: k03a, trajectory: "03", start: 0, frames: 400, seed: 2030}
  - {name: k03b, trajectory: "03", start: 400, frames: 400, seed: 2031}
  - {name: k04a, trajectory: "04", start: 0, frames: 271, seed: 2040}
  - {name: k05a, trajectory: "05", start: 0, frames: 400, seed: 2050}
  - {name: k05b, trajectory: "05", start: 1000, frames: 400, seed: 2051}
  - {name: k05c, trajectory: "05", start: 2000, frames: 400, seed: 2052}
  - {name: k06a, trajectory: "06", start: 0, frames: 400, seed: 2060}
  - {name: k06b, trajectory: "06", start: 600, frames: 400, seed: 2061}
  - {name: k07a, trajectory: "07", start: 0, frames: 400, seed: 2070}
  - {name: k07b, trajectory: "07", start: 600, frames: 400, seed: 2071}
  - {name: k08a, trajectory: "08", start: 0, frames: 400, seed: 2080}
  - {name: k08b, trajectory: "08", start: 1000, frames: 400, seed: 2081}
  - {name: k08c, trajectory: "08", start: 2000, frames: 400, seed: 2082}
  - {name: k08d, trajectory: "08", start: 3000, frames: 400, seed: 2083}
  # Random drives: tighter turns (15-45 m radius) and speed changes of 4-13 m/s.
  - {name: r00, frames: 400, seed: 3000}
  - {name: r01, frames: 400, seed: 3001}
  - {name: r02, frames: 400, seed: 3002}
  - {name: r03, frames: 400, seed: 3003}
  - {name: r04, frames: 400, seed: 3004}
  - {name: r05, frames: 400, seed: 3005}
  - {name: r06, frames: 400, seed: 3006}
  - {name: r07, frames: 400, seed: 3007}
  - {name: r08, frames: 400, seed: 3008}
  - {name: r09, frames: 400, seed: 3009}
  - {name: r10, frames: 400, seed: 3010}
  - {name: r11, frames: 400, seed: 3011}
  - {name: r12, frames: 400, seed: 3012}
  - {name: r13, frames: 400, seed: 3013}
  # Added for the version 2.1 fine-tune: sharp corners (7-12 m radius, up to 7 deg a frame),
  # where version 2 turned the wrong way on t10b, and stops, where a still camera must stay
  # still; two of them through a noisier sensor with exposure steps.
  - {name: s00, profile: sharp_turns, frames: 300, seed: 4000}
  - {name: s01, profile: sharp_turns, frames: 300, seed: 4001}
  - {name: s02, profile: sharp_turns, frames: 300, seed: 4002, noise: 0.01, exposure_step: 0.3}
  - {name: s03, profile: sharp_turns, frames: 300, seed: 4003}
  - {name: g00, profile: stop_and_go, frames: 300, seed: 4100}
  - {name: g01, profile: stop_and_go, frames: 300, seed: 4101, noise: 0.01, exposure_step: 0.3}

validation:
  # Scored during training (the first 200 frames of each). Versions 2 and 2.1 were
  # validated on "09" alone (the lowest t_rel of the network alone picked best.pt), the
  # depth fine-tune of version 2.2 on all four (the lowest depth Abs Rel).
  - {name: "09", trajectory: "09", start: 0, frames: 300, seed: 109}
  - {name: v09b, trajectory: "09", start: 800, frames: 300, seed: 1209}
  - {name: v03, frames: 300, seed: 9120}
  - {name: v04, profile: sharp_turns, frames: 300, seed: 9130}

test:
  # The model card's drives: neither training nor the choice of best.pt saw them. "10" is
  # the drive of the earlier model cards.
  - {name: "10", trajectory: "10", start: 0, frames: 300, seed: 110}
  - {name: t10b, trajectory: "10", start: 600, frames: 300, seed: 1110}
  - {name: t01, frames: 300, seed: 9110}
  - {name: t02, frames: 300, seed: 9101}
