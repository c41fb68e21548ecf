"""The network in bfloat16: float32 out, close to float32, and still led by its input."""

from dataclasses import dataclass

import numpy as np
import pytest
import torch
from vo_testkit import BASELINE, INTRINSICS, PERIOD_NS, START_NS, texture_frames, tiny_model

from sganvo_ros.vo.network_precision import (
    PrecisionNetwork,
    as_float32,
    check_network_precision,
    native_bfloat16,
    resolved_precision,
)
from sganvo_ros.vo.odometer import Odometer, OdometerConfig

FRAMES = texture_frames(6)


def _run(odometer):
    return [
        odometer.step(left, right, INTRINSICS, START_NS + i * PERIOD_NS, BASELINE)
        for i, (left, right) in enumerate(FRAMES)
    ]


def test_an_unknown_precision_is_refused_in_one_line():
    with pytest.raises(ValueError, match="must be one of auto, float32, bfloat16"):
        check_network_precision("float16")
    with pytest.raises(ValueError, match="network_precision"):
        OdometerConfig(network_precision="half")


def test_every_bfloat16_tensor_comes_back_as_float32():
    @dataclass(frozen=True)
    class Carrier:
        pairs: list[tuple[torch.Tensor, torch.Tensor]]
        flag: torch.Tensor
        name: str

    half = torch.ones(2, dtype=torch.bfloat16)
    carried = as_float32(Carrier([(half, half * 2)], torch.tensor([True]), "x"))
    assert [t.dtype for pair in carried.pairs for t in pair] == [torch.float32] * 2
    assert carried.flag.dtype == torch.bool and carried.name == "x"
    assert torch.equal(carried.pairs[0][1], torch.full((2,), 2.0))


def test_the_network_in_bfloat16_follows_float32_and_its_input():
    model = tiny_model()
    estimates = {}
    for name, odometer in (
        ("float32", Odometer(model, OdometerConfig(network_precision="float32"))),
        ("bfloat16", Odometer(model, OdometerConfig(network_precision="bfloat16"))),
    ):
        estimates[name] = _run(odometer)
    for exact_e, fast_e in zip(estimates["float32"], estimates["bfloat16"], strict=True):
        assert fast_e.network_depth.dtype == np.float32
        assert np.all(np.isfinite(fast_e.network_depth)) and np.all(np.isfinite(fast_e.t_odom_cam))
        # bfloat16 keeps about three digits: the network's depth within 2 % of float32's
        relative = np.abs(fast_e.network_depth / exact_e.network_depth - 1.0)
        assert float(np.median(relative)) < 0.02
        np.testing.assert_allclose(
            fast_e.network_t_prev_cur[:3, 3], exact_e.network_t_prev_cur[:3, 3], atol=2e-3
        )
    # and it still reads the images: different frames, different depth and motion
    depths = [e.network_depth for e in estimates["bfloat16"][1:]]
    assert np.abs(depths[0] - depths[1]).max() > 0
    motions = [e.network_t_prev_cur[:3, 3] for e in estimates["bfloat16"][1:]]
    assert np.abs(motions[0] - motions[1]).max() > 0


def test_the_recurrence_in_bfloat16_hands_on_float32_states():
    model = tiny_model()
    state = model.initial_state(1, dtype=torch.float32)
    with torch.inference_mode():
        hidden = PrecisionNetwork(model, "bfloat16").top_down(state)
    assert [t.dtype for pair in hidden for t in pair] == [torch.float32] * 2 * len(hidden)


def test_auto_is_bfloat16_on_a_cpu_that_has_it_and_float32_elsewhere():
    native = native_bfloat16("cpu")
    assert resolved_precision("auto", "cpu") == ("bfloat16" if native else "float32")
    assert resolved_precision("auto", "cuda") == "float32"  # not measured on a GPU
    assert resolved_precision("float32", "cpu") == "float32"
    assert resolved_precision("bfloat16", "cuda") == "bfloat16"


def test_the_odometer_changes_precision_when_reconfigured():
    odometer = Odometer(tiny_model())
    assert odometer.network.requested == "auto"
    assert odometer.network.precision == resolved_precision("auto", "cpu")
    odometer.reconfigure(OdometerConfig(network_precision="float32"))
    assert odometer.network.precision == "float32"
    odometer.reconfigure(OdometerConfig(network_precision="bfloat16"))
    assert odometer.network.precision == "bfloat16"
    assert all(np.isfinite(e.t_odom_cam).all() for e in _run(odometer))


def test_only_bfloat16_without_its_own_arithmetic_counts_as_emulated():
    model = tiny_model()
    assert not PrecisionNetwork(model, "float32").emulated
    assert PrecisionNetwork(model, "bfloat16").emulated == (not native_bfloat16("cpu"))
    assert isinstance(native_bfloat16("cpu"), bool)
