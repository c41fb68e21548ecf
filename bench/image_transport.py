"""Do camera images of each size arrive over DDS? Delivered images per transport and QoS.

vo_node at KITTI's full colour size lost most of its stereo pairs as unpaired images. This
isolates the transport: a publisher process sends ``--count`` images at ``--rate`` Hz, a
subscriber process counts what arrives, for each image size and encoding, best-effort and
reliable QoS, with Fast DDS's defaults and with ``config/fastdds_large_images.xml``. With
``--busy N`` that many processes spin beside them, as a busy robot computer would.

    .venv/bin/python bench/image_transport.py [--count 100] [--rate 10] [--busy 2]

Prints a markdown table and the machine.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import subprocess
import sys
import time
from pathlib import Path

from machine import cpu_name

ROOT = Path(__file__).resolve().parents[1]
PROFILE = ROOT / "config" / "fastdds_large_images.xml"
IMAGES = (("416x128", 416, 128, "rgb8", 3), ("1241x376", 1241, 376, "mono8", 1),
          ("1241x376", 1241, 376, "rgb8", 3))  # fmt: skip
SETTLE_S = 1.0  # discovery, before the first image and after the last


def publish(width: int, height: int, encoding: str, channels: int, args) -> None:
    """Publish ``args.count`` images once a subscriber is matched."""
    import numpy as np
    import rclpy
    from sensor_msgs.msg import Image

    rclpy.init()
    node = rclpy.create_node("image_transport_publisher")
    publisher = node.create_publisher(Image, "image_transport", qos(args.reliability))
    while publisher.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.1)
    time.sleep(SETTLE_S)
    pixels = np.random.default_rng(0).integers(0, 256, height * width * channels, np.uint8)
    data = pixels.tobytes()
    for index in range(args.count):
        message = Image(height=height, width=width, encoding=encoding, data=data)
        message.step, message.header.frame_id = width * channels, str(index)
        publisher.publish(message)
        time.sleep(1.0 / args.rate)
    time.sleep(SETTLE_S)
    rclpy.shutdown()


def subscribe(args) -> None:
    """Count the images that arrive until ``args.seconds`` have passed; print the count."""
    import rclpy
    from sensor_msgs.msg import Image

    rclpy.init()
    node = rclpy.create_node("image_transport_subscriber")
    received: set[str] = set()
    node.create_subscription(
        Image, "image_transport", lambda m: received.add(m.header.frame_id), qos(args.reliability)
    )
    deadline = time.monotonic() + args.seconds
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(len(received))
    rclpy.shutdown()


def qos(reliability: str):
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    policy = (
        ReliabilityPolicy.BEST_EFFORT
        if reliability == "best_effort"
        else (ReliabilityPolicy.RELIABLE)
    )
    return QoSProfile(depth=5, history=HistoryPolicy.KEEP_LAST, reliability=policy)


def spin_forever() -> None:
    while True:
        pass


def delivered(image, reliability: str, profile: bool, args) -> int:
    """Images the subscriber got of ``args.count``, in fresh processes on a domain of their own."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain))
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if profile:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    seconds = args.count / args.rate + 4 * SETTLE_S + 10
    common = ["--count", str(args.count), "--rate", str(args.rate), "--reliability", reliability]
    subscriber = subprocess.Popen(
        [sys.executable, __file__, "--role", "subscribe", "--seconds", str(seconds), *common],
        env=env, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    _, width, height, encoding, channels = image
    subprocess.run(
        [sys.executable, __file__, "--role", "publish", "--image", f"{width},{height},"
         f"{encoding},{channels}", *common],
        env=env, timeout=seconds + 30, check=True,
    )  # fmt: skip
    out, _ = subscriber.communicate(timeout=seconds + 30)
    return int(out.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=100)
    parser.add_argument("--rate", type=float, default=10.0)
    parser.add_argument("--busy", type=int, default=0, help="processes spinning beside it")
    parser.add_argument("--domain", type=int, default=71, help="ROS_DOMAIN_ID of the test")
    parser.add_argument("--role", choices=("publish", "subscribe"), help=argparse.SUPPRESS)
    parser.add_argument("--image", help=argparse.SUPPRESS)
    parser.add_argument("--reliability", default="best_effort", help=argparse.SUPPRESS)
    parser.add_argument("--seconds", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == "publish":
        width, height, encoding, channels = args.image.split(",")
        publish(int(width), int(height), encoding, int(channels), args)
        return 0
    if args.role == "subscribe":
        subscribe(args)
        return 0
    spinners = [
        multiprocessing.Process(target=spin_forever, daemon=True) for _ in range(args.busy)
    ]
    for spinner in spinners:
        spinner.start()
    rows = []
    try:
        for image in IMAGES:
            name, width, height, encoding, channels = image
            size_mb = width * height * channels / 1e6
            for reliability in ("best_effort", "reliable"):
                counts = [delivered(image, reliability, p, args) for p in (False, True)]
                rows.append(
                    f"| {name} {encoding} ({size_mb:.2f} MB) | {reliability} | "
                    f"{counts[0]} / {args.count} | {counts[1]} / {args.count} |"
                )
    finally:
        for spinner in spinners:
            spinner.terminate()
    print(
        f"{args.count} images at {args.rate:g} Hz, {args.busy} busy processes beside; "
        f"{cpu_name()}, {os.cpu_count()} logical CPUs\n"
    )
    print("| image | QoS | Fast DDS defaults | fastdds_large_images.xml |")
    print("|---|---|---|---|")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
