"""``sganvo-play``: replay a rosbag2 onto ROS topics with its recorded timing.

For machines with rclpy but without ``ros2 bag play`` (a PyPI ROS install). Messages go
out as the bag stores them, serialized CDR handed to ``Publisher.publish(bytes)``, so no
message is decoded or re-encoded on the way and every stamp stays as recorded. Timing
follows the bag's receive times, scaled by ``--rate``; ``--clock`` publishes ``/clock``
for nodes running with ``use_sim_time``.

A record that cannot be read (a damaged chunk or page part-way through the bag) stops the
replay with an error naming the bag and the record, after what came before it has been
delivered: exit status 2. Skipping it instead would hand subscribers a gap they cannot see
from the stamps alone, and a replay that exits 0 is taken for a whole bag.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock

from sganvo_ros.arguments import int_in_range, non_negative_float, positive_float
from sganvo_ros.stop_signals import StopSignals

LOG = logging.getLogger("sganvo_ros.ros.play")
MATCH_SETTLE_S = 0.5
DELIVERY_TIMEOUT_S = 5.0  # how long the last messages may take to be acknowledged
POLL_S = 0.1  # the longest sleep between checks that the context is still up
MAX_QOS_DEPTH = 2**31 - 1  # the largest history depth rclpy passes on


class BagPlayError(ValueError):
    """A bag that cannot be replayed; the text names the bag or topic."""


def message_class(msgtype: str, topic: str):
    """Return the rclpy class of a rosbag2 type name such as ``sensor_msgs/msg/Image``."""
    package, _, name = msgtype.rpartition("/msg/")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError, ValueError):
        raise BagPlayError(f"{topic}: message type {msgtype} is not installed") from None


@contextmanager
def _opened(bag: Path) -> Iterator[Reader]:
    """Open a bag for reading, or BagPlayError naming it."""
    if not bag.exists():
        raise BagPlayError(f"{bag}: no such bag")
    try:
        reader = Reader(bag)
        reader.open()
    except Exception as err:  # rosbags raises several types for unreadable bags
        raise BagPlayError(f"{bag}: not a readable rosbag2 ({err})") from None
    try:
        yield reader
    finally:
        reader.close()


def _records(bag: Path, records: Iterable) -> Iterator:
    """Yield ``records``, turning a failure to read the next one into BagPlayError."""
    iterator = iter(records)
    index = 0
    while True:
        try:
            record = next(iterator)
        except StopIteration:
            return
        except Exception as err:  # rosbags raises ReaderError, apsw CorruptError, struct.error
            raise BagPlayError(
                f"{bag}: record {index} of the replayed topics is damaged ({err}); "
                f"stopped after the {index} before it"
            ) from None
        yield record
        index += 1


class Player:
    """Publishers for a bag's topics and the paced loop that feeds them."""

    def __init__(
        self,
        node,
        bag: Path,
        rate: float = 1.0,
        clock_hz: float | None = None,
        topics: list[str] | None = None,
        qos_depth: int = 10,
        signals: StopSignals | None = None,
    ) -> None:
        self.node, self.bag, self.rate = node, bag, rate
        self.signals = signals
        self.clock_period = 1.0 / clock_hz if clock_hz else None
        with _opened(bag) as reader:
            available = {c.topic: c.msgtype for c in reader.connections}
        missing = sorted(set(topics or []) - set(available))
        if missing:
            raise BagPlayError(f"{bag}: no topic(s) {', '.join(missing)} in the bag")
        self.topics = sorted(topics or available)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=qos_depth,
            reliability=ReliabilityPolicy.RELIABLE,
        )
        self.publishers = {
            t: node.create_publisher(message_class(available[t], t), t, qos) for t in self.topics
        }
        self.clock_pub = None
        if clock_hz:
            self.clock_pub = node.create_publisher(Clock, "/clock", 10)
        self.published = 0

    def wait_for_subscribers(self, timeout_s: float) -> bool:
        """Wait until every replayed topic has a matched subscriber; False on timeout.

        DDS matches each end of a topic on its own: a subscriber may not have matched this
        publisher yet when this side sees it, and a best-effort one drops what arrives
        before. Nothing on this side can observe that, so after the match this waits
        ``MATCH_SETTLE_S`` more (localhost discovery takes milliseconds).
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.running():
            if all(p.get_subscription_count() > 0 for p in self.publishers.values()):
                time.sleep(MATCH_SETTLE_S)
                return True
            time.sleep(0.01)
        return False

    def wait_until_delivered(self, timeout_s: float = DELIVERY_TIMEOUT_S) -> bool:
        """Wait until reliable subscribers acknowledged every message; False on timeout.

        Without it the process could exit while the last messages are still in flight.
        """
        timeout = Duration(nanoseconds=int(timeout_s * 1e9))
        return all(p.wait_for_all_acked(timeout) for p in self.publishers.values())

    def play_once(self) -> None:
        """Publish the bag once, paced by its receive times over ``rate``."""
        with _opened(self.bag) as reader:
            connections = [c for c in reader.connections if c.topic in self.publishers]
            start_wall: float | None = None
            first_ns = 0
            records = _records(self.bag, reader.messages(connections=connections))
            for connection, timestamp, raw in records:
                if start_wall is None:
                    start_wall, first_ns = time.monotonic(), timestamp
                target = start_wall + (timestamp - first_ns) * 1e-9 / self.rate
                self._wait_until(target, timestamp)
                if not self.running():
                    return
                if self.clock_pub is not None:
                    self._publish_clock(timestamp)
                self.publishers[connection.topic].publish(bytes(raw))
                self.published += 1

    def running(self) -> bool:
        """Neither a stop signal came nor was the context shut down."""
        stopped = self.signals is not None and self.signals.requested
        return not stopped and self.node.context.ok()

    def _wait_until(self, target: float, bag_ns: int) -> None:
        while self.running():
            remaining = target - time.monotonic()
            if remaining <= 0:
                return
            time.sleep(min(remaining, self.clock_period or POLL_S))
            if self.clock_pub is None:
                continue
            # /clock keeps ticking between messages, ending at the next message's time
            behind_s = max(0.0, target - time.monotonic()) * self.rate
            self._publish_clock(bag_ns - int(behind_s * 1e9))

    def _publish_clock(self, stamp_ns: int) -> None:
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = sec, nanosec
        self.clock_pub.publish(msg)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sganvo-play", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="rosbag2 folder (MCAP or SQLite 3)")
    parser.add_argument(
        "--rate", type=positive_float, default=1.0, help="speed factor (default 1)"
    )
    parser.add_argument(
        "--clock",
        type=positive_float,
        nargs="?",
        const=40.0,
        default=None,
        metavar="HZ",
        help="publish /clock from the bag's time, at HZ between messages (default 40)",
    )
    parser.add_argument("--loop", action="store_true", help="replay until interrupted")
    parser.add_argument("--topics", nargs="+", help="replay only these topics")
    parser.add_argument(
        "--wait-for-subscribers",
        type=non_negative_float,
        default=0.0,
        metavar="S",
        help="first wait up to S seconds until every replayed topic has a subscriber "
        "(then 0.5 s more, for the subscribers to match back)",
    )
    parser.add_argument(
        "--qos-depth",
        type=int_in_range(1, MAX_QOS_DEPTH),
        default=10,
        help="publisher history depth",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    """Replay a bag; 0 when done or interrupted, 2 on a bad bag or argument."""
    args, ros_args = build_parser().parse_known_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    context = rclpy.Context()
    rclpy.init(args=["sganvo-play", *ros_args], context=context)
    node = rclpy.create_node("sganvo_play", context=context)
    # SIGINT/SIGTERM only set a flag that the paced loop checks: a KeyboardInterrupt raised
    # inside a DDS call could leave the replay hanging instead of stopping it
    with StopSignals() as signals:
        return _play(args, context, node, signals)


def _play(args: argparse.Namespace, context, node, signals: StopSignals) -> int:
    """Replay the bag of ``args`` until it ends or a stop signal comes; main's exit status."""
    try:
        player = Player(
            node, args.bag, args.rate, args.clock, args.topics, args.qos_depth, signals
        )
        if args.wait_for_subscribers > 0 and not player.wait_for_subscribers(
            args.wait_for_subscribers
        ):
            LOG.warning("not every topic has a subscriber after %.1f s", args.wait_for_subscribers)
        start = time.monotonic()
        try:
            while player.running():
                player.play_once()
                if not args.loop:
                    break
        except BagPlayError:
            player.wait_until_delivered()  # what was played before the damage still arrives
            raise
        # stopped by a signal: go at once, without waiting for acknowledgements
        if player.running() and not player.wait_until_delivered():
            LOG.warning("some messages were not acknowledged within %.0f s", DELIVERY_TIMEOUT_S)
        LOG.info(
            "published %d messages on %d topics in %.1f s",
            player.published,
            len(player.topics),
            time.monotonic() - start,
        )
        return 0
    except BagPlayError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


if __name__ == "__main__":
    sys.exit(main())
