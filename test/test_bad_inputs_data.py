"""``sganvo-kitti2bag`` and ``sganvo-synth`` on damaged folders, files and arguments.

Each row builds a damaged input from a 3-frame, 32x16 synthetic KITTI sequence (or none) and
names what the one error line must mention; :mod:`bad_input_testkit` checks the contract.
"""

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
from bad_input_testkit import BadInput, assert_refused, cases
from kitti_testkit import gray_sequence, raw_drive

from sganvo_ros.data.kitti2bag import main as kitti2bag
from sganvo_ros.data.synth import main as synth
from sganvo_ros.data.synth import synthesize
from sganvo_ros.pose_file import write_poses

CALIB_LINES = {"P2": 3, "P3": 4}  # write_calibration's order: P0, P1, P2, P3, Tr


def _sequence(tmp: Path) -> Path:
    synthesize(tmp / "kitti", "00", frames=3, size=(32, 16), seed=1)
    return tmp / "kitti" / "sequences" / "00"


def _convert(damage: Callable[[Path], None], *extra: str) -> Callable[[Path], list[str]]:
    """Return a ``build`` that damages a fresh sequence folder, then converts it to ``out``."""

    def build(tmp: Path) -> list[str]:
        damage(_sequence(tmp))
        return [str(tmp / "kitti"), "--sequence", "00", "--out", str(tmp / "out"), *extra]

    return build


def _calib_value(
    key: str, index: int, value: str, line: int | None = None
) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        path = folder / "calib.txt"
        lines = path.read_text().splitlines()
        number = (line or CALIB_LINES[key]) - 1
        name, _, numbers = lines[number].partition(":")
        fields = numbers.split()
        fields[index] = value
        lines[number] = f"{name}: {' '.join(fields)}"
        path.write_text("\n".join(lines) + "\n")

    return damage


def _write(relative: str, data: bytes | str) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        path = folder / relative
        path.write_bytes(data if isinstance(data, bytes) else data.encode())

    return damage


def _append(relative: str, data: bytes) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        path = folder / relative
        path.write_bytes(path.read_bytes() + data)

    return damage


def _image(relative: str, width: int, height: int) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        cv2.imwrite(str(folder / relative), np.zeros((height, width, 3), np.uint8))

    return damage


def _poses(data: bytes) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        (folder.parents[1] / "poses" / "00.txt").write_bytes(data)

    return damage


def _out_is_a_file(tmp: Path) -> list[str]:
    _sequence(tmp)
    (tmp / "taken").write_text("not a bag folder\n")
    return [str(tmp / "kitti"), "--sequence", "00", "--out", str(tmp / "taken")]


KITTI2BAG = [
    BadInput("calib-not-utf8", _convert(_append("calib.txt", b"\xff\xfe\n")), "not UTF-8"),
    BadInput("calib-fx-zero", _convert(_calib_value("P2", 0, "0")), "calib.txt:3: P2"),
    BadInput("calib-fy-negative", _convert(_calib_value("P3", 5, "-1")), "calib.txt:4: P3"),
    BadInput("calib-nan", _convert(_calib_value("P3", 2, "nan")), "calib.txt:4: P3"),
    BadInput("calib-inf", _convert(_calib_value("P2", 3, "inf")), "calib.txt:3: P2"),
    BadInput("calib-negative-baseline", _convert(_calib_value("P3", 3, "20")), "calib.txt:4"),
    BadInput("calib-short-line", _convert(_write("calib.txt", "P2: 1 2 3\n")), "calib.txt:1"),
    BadInput("calib-empty", _convert(_write("calib.txt", "")), "calib.txt: missing P2, P3"),
    BadInput("times-not-utf8", _convert(_write("times.txt", b"0\n\xff\n")), "times.txt"),
    BadInput("times-nan", _convert(_write("times.txt", "0\nnan\n0.2\n")), "times.txt:2"),
    BadInput("times-inf", _convert(_write("times.txt", "0\n0.1\ninf\n")), "times.txt:3"),
    BadInput("times-backwards", _convert(_write("times.txt", "0\n0.2\n0.1\n")), "times.txt:3"),
    BadInput("times-repeated", _convert(_write("times.txt", "0\n0.1\n0.1\n")), "times.txt:3"),
    BadInput("times-negative", _convert(_write("times.txt", "-1\n0\n0.1\n")), "times.txt:1"),
    BadInput("times-not-a-stamp", _convert(_write("times.txt", "0\n1\n1e30\n")), "times.txt"),
    BadInput("times-short", _convert(_write("times.txt", "0\n0.1\n")), "times.txt"),
    BadInput("left-image-size", _convert(_image("image_2/000001.png", 40, 20)), "000001.png"),
    # Two frames are written before this one fails: the partial bag must go.
    BadInput("right-image-size", _convert(_image("image_3/000002.png", 16, 8)), "000002.png"),
    BadInput("image-not-png", _convert(_write("image_2/000001.png", b"junk")), "000001.png"),
    BadInput("poses-not-utf8", _convert(_poses(b"\xff\xfe\n")), "poses/00.txt"),
    BadInput("poses-short", _convert(_poses(b"1 0 0 0 0 1 0 0 0 0 1 0\n")), "poses/00.txt"),
    BadInput("no-calib", _convert(lambda folder: (folder / "calib.txt").unlink()), "calib.txt"),
    BadInput(
        "no-such-sequence",
        lambda tmp: [str(tmp), "--sequence", "07", "--out", str(tmp / "out")],
        "sequences/07",
    ),
    BadInput("start-time-nan", _convert(lambda _: None, "--start-time", "nan"), "--start-time"),
    BadInput("start-time-beyond-stamps", _convert(lambda _: None, "--start-time", "3e9"), "times"),
    BadInput("out-is-a-file", _out_is_a_file, "taken"),
    BadInput(
        "odometry-root-without-sequence",
        lambda tmp: [str(_sequence(tmp).parents[1]), "--out", str(tmp / "out")],
        "--sequence",
    ),
    BadInput(
        "cameras-gray-without-image_0", _convert(lambda _: None, "--cameras", "gray"), "image_0"
    ),
]


def _gray(damage: Callable[[Path], None]) -> Callable[[Path], list[str]]:
    """Return a ``build`` that damages a fresh grayscale sequence, then converts it."""

    def build(tmp: Path) -> list[str]:
        damage(gray_sequence(tmp / "kitti", 3, (32, 16)))
        return [str(tmp / "kitti"), "--sequence", "00", "--out", str(tmp / "out")]

    return build


def _raw(damage: Callable[[Path], None], *extra: str) -> Callable[[Path], list[str]]:
    """Return a ``build`` that damages a fresh raw drive (``damage(drive)``), then converts it."""

    def build(tmp: Path) -> list[str]:
        drive = raw_drive(tmp / "raw", 3)
        damage(drive)
        return [str(drive), "--out", str(tmp / "out"), *extra]

    return build


def _edit_line(relative: str, number: int, text: str) -> Callable[[Path], None]:
    """Replace line ``number`` (from 1) of ``relative``, from the drive folder, with ``text``."""

    def damage(drive: Path) -> None:
        path = drive / relative
        lines = path.read_text().splitlines()
        lines[number - 1] = text
        path.write_text("\n".join(lines) + "\n")

    return damage


def _remove(relative: str) -> Callable[[Path], None]:
    return lambda drive: (drive / relative).unlink()


CAM_TO_CAM = "../calib_cam_to_cam.txt"
P_RECT_03 = 34  # raw_drive's line of P_rect_03 (2 header lines, 8 a camera)
SHORT_OXTS = "49.0 8.4 116.4 0 0 0\n"

GRAY_AND_RAW = [
    BadInput(
        "gray-calib-negative-baseline",
        _gray(_calib_value("P1", 3, "20", line=2)),
        "calib.txt:2: P1",
    ),
    BadInput("gray-calib-without-P0", _gray(_write("calib.txt", "P1: " + "1 " * 12 + "\n")), "P0"),
    BadInput("raw-with-sequence", _raw(lambda _: None, "--sequence", "00"), "--sequence"),
    BadInput("raw-with-start-time", _raw(lambda _: None, "--start-time", "5"), "--start-time"),
    BadInput(
        "raw-timestamp-not-a-time",
        _raw(_edit_line("image_02/timestamps.txt", 2, "13:02:25")),
        "image_02/timestamps.txt:2",
    ),
    BadInput(
        "raw-timestamp-backwards",
        _raw(_edit_line("image_02/timestamps.txt", 3, "2011-09-26 13:02:25.0")),
        "image_02/timestamps.txt:3",
    ),
    BadInput(
        "raw-timestamps-short",
        _raw(_write("image_02/timestamps.txt", "2011-09-26 13:02:25.0\n")),
        "timestamps.txt",
    ),
    BadInput("raw-no-timestamps", _raw(_remove("image_02/timestamps.txt")), "timestamps.txt"),
    BadInput("raw-no-cam-to-cam", _raw(_remove(CAM_TO_CAM)), "calib_cam_to_cam.txt"),
    BadInput(
        "raw-cam-to-cam-not-utf8", _raw(_append(CAM_TO_CAM, b"\xff\n")), "calib_cam_to_cam.txt"
    ),
    BadInput(
        "raw-cam-to-cam-without-P_rect_03",
        _raw(_edit_line(CAM_TO_CAM, P_RECT_03, "")),
        "calib_cam_to_cam.txt: missing P_rect_03",
    ),
    BadInput(
        "raw-cam-to-cam-not-a-number",
        _raw(_edit_line(CAM_TO_CAM, P_RECT_03, "P_rect_03: 1 2 x")),
        f"calib_cam_to_cam.txt:{P_RECT_03}",
    ),
    BadInput(
        "raw-cam-to-cam-nan",
        _raw(_edit_line(CAM_TO_CAM, P_RECT_03, "P_rect_03: " + "nan " * 12)),
        f"calib_cam_to_cam.txt:{P_RECT_03}: P_rect_03",
    ),
    BadInput(
        "raw-cam-to-cam-negative-baseline",
        _raw(_edit_line(CAM_TO_CAM, P_RECT_03, "P_rect_03: 20 0 16 9 0 20 8 0 0 0 1 0")),
        f"calib_cam_to_cam.txt:{P_RECT_03}: P_rect_03 gives a stereo baseline",
    ),
    BadInput(
        "raw-R_rect-not-a-rotation",
        _raw(_edit_line(CAM_TO_CAM, 9, "R_rect_00: 2 0 0 0 1 0 0 0 1")),
        "calib_cam_to_cam.txt:9: R_rect_00",
    ),
    BadInput(
        "raw-image-not-S_rect",
        _raw(_image("image_03/data/0000000001.png", 40, 20)),
        "0000000001.png",
    ),
    BadInput("raw-image-not-png", _raw(_write("image_02/data/0000000002.png", b"junk")), ".png"),
    BadInput(
        "raw-velo-to-cam-not-a-rotation",
        _raw(_edit_line("../calib_velo_to_cam.txt", 2, "R: 0 0 0 0 0 0 0 0 0")),
        "calib_velo_to_cam.txt:2: R",
    ),
    BadInput(
        "raw-oxts-short",
        _raw(_write("oxts/data/0000000001.txt", SHORT_OXTS)),
        "0000000001.txt:1",
    ),
    BadInput(
        "raw-oxts-not-on-earth",
        _raw(_write("oxts/data/0000000001.txt", "95 8.4 116.4 0 0 0" + " 0" * 24 + "\n")),
        "0000000001.txt:1: latitude 95",
    ),
    BadInput(
        "raw-oxts-yaw-nan",
        _raw(_write("oxts/data/0000000001.txt", "49 8.4 116.4 0 0 nan" + " 0" * 24 + "\n")),
        "0000000001.txt:1: yaw",
    ),
    BadInput("raw-oxts-missing", _raw(_remove("oxts/data/0000000002.txt")), "0000000002.txt"),
]


@cases(GRAY_AND_RAW)
def test_gray_and_raw_kitti2bag_refuses(case, tmp_path, capsys):
    assert_refused(kitti2bag, case, tmp_path, capsys)


@cases(KITTI2BAG)
def test_kitti2bag_refuses(case, tmp_path, capsys):
    assert_refused(kitti2bag, case, tmp_path, capsys)


def _synth(*args: str) -> Callable[[Path], list[str]]:
    return lambda tmp: ["--out", str(tmp / "out"), "--size", "32x16", "--frames", "3", *args]


def _trajectory(data: bytes | None) -> Callable[[Path], list[str]]:
    """Drive along ``tmp/trajectory.txt`` holding ``data`` (None: no such file)."""

    def build(tmp: Path) -> list[str]:
        if data is not None:
            (tmp / "trajectory.txt").write_bytes(data)
        return _synth("--trajectory", str(tmp / "trajectory.txt"))(tmp)

    return build


def _nan_pose(tmp: Path) -> list[str]:
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[1, :3, 3] = np.nan  # the mark of a failed frame in an estimate
    write_poses(tmp / "trajectory.txt", poses)
    return _synth("--trajectory", str(tmp / "trajectory.txt"))(tmp)


def _synth_out_is_a_file(tmp: Path) -> list[str]:
    (tmp / "taken").write_text("not a folder\n")
    return ["--out", str(tmp / "taken"), "--size", "32x16", "--frames", "3"]


def _sequences_is_a_file(tmp: Path) -> list[str]:
    (tmp / "out").mkdir()
    (tmp / "out" / "sequences").write_text("not a folder\n")
    return _synth()(tmp)


IDENTITY = b"1 0 0 0 0 1 0 0 0 0 1 0\n"

SYNTH = [
    BadInput("size-zero", _synth("--size", "0x0"), "--size"),
    BadInput("size-too-small", _synth("--size", "4x4"), "--size"),
    BadInput("size-too-large", _synth("--size", "99999x99999"), "--size"),
    BadInput("size-not-a-size", _synth("--size", "416by128"), "--size"),
    BadInput("frames-negative", _synth("--frames", "-1"), "--frames"),
    BadInput("frames-zero", _synth("--frames", "0"), "--frames"),
    BadInput("frames-absurd", _synth("--frames", "99999999999999999999"), "--frames"),
    BadInput("seed-negative", _synth("--seed", "-1"), "--seed"),
    BadInput("start-negative", _synth("--start", "-1"), "--start"),
    BadInput("start-without-trajectory", _synth("--start", "2"), "--start"),
    BadInput("sequence-a-path", _synth("--sequence", "../../elsewhere"), "sequence"),
    BadInput("trajectory-missing", _trajectory(None), "trajectory.txt"),
    BadInput("trajectory-not-utf8", _trajectory(b"\xff\xfe 1 2\n"), "trajectory.txt"),
    BadInput("trajectory-short-line", _trajectory(b"1 2 3\n"), "trajectory.txt:1"),
    BadInput("trajectory-huge", _trajectory(b"1e308 0 0 0 0 1 0 0 0 0 1 0\n"), "trajectory.txt"),
    BadInput("trajectory-zeros", _trajectory(b"0 0 0 0 0 0 0 0 0 0 0 0\n" * 3), "trajectory.txt"),
    BadInput("trajectory-nan-pose", _nan_pose, "trajectory.txt"),
    BadInput("trajectory-too-short", _trajectory(IDENTITY), "trajectory.txt"),
    BadInput("out-is-a-file", _synth_out_is_a_file, "taken"),
    BadInput("out-sequences-is-a-file", _sequences_is_a_file, "sequences"),
]


@cases(SYNTH)
def test_synth_refuses(case, tmp_path, capsys):
    assert_refused(synth, case, tmp_path, capsys)
