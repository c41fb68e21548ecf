"""The SGANVO stack: shapes, recurrence, gradients, input checks and a tiny over-fit."""

import dataclasses
import json

import pytest
import torch
import torch.nn.functional as F
from model_testkit import (
    BASELINE,
    FX,
    HEIGHT,
    PLANE_DEPTH,
    WIDTH,
    intrinsics,
    plane_window,
    random_window,
    tiny_config,
)

from sganvo_ros.losses import LossWeights, critic_loss, generator_loss
from sganvo_ros.model import GENERATOR_PARTS, SGANVO, SGANVOConfig, SGANVOCritics, SGANVOState
from sganvo_ros.model.critic import Critic
from sganvo_ros.model.layers import max_pool_2x2


@pytest.mark.parametrize("num_layers", [1, 2, 3])
@pytest.mark.parametrize("window", [2, 3])
def test_output_shapes(num_layers: int, window: int) -> None:
    torch.manual_seed(0)
    cfg = tiny_config(num_layers, window)
    model = SGANVO(cfg)
    batch = 2
    left, right = random_window(batch, window)
    outputs, state = model.forward_window(
        left, intrinsics(batch), torch.full((batch,), BASELINE), right
    )
    assert len(outputs) == window
    for out in outputs:
        assert len(out.disparities) == cfg.num_scales == 2
        for scale, (disp, right_disp) in enumerate(
            zip(out.disparities, out.right_disparities, strict=True)
        ):
            assert disp.shape == (batch, 1, HEIGHT // 2**scale, WIDTH // 2**scale)
            assert right_disp.shape == disp.shape
            assert bool(((disp >= cfg.min_disparity) & (disp <= cfg.max_disparity)).all())
        assert out.depth.shape == (batch, 1, HEIGHT, WIDTH)
        assert out.pose_vec.shape == (batch, 6)
        assert out.t_prev_cur.shape == (batch, 4, 4)
        assert out.reconstruction.shape == (batch, 3, HEIGHT, WIDTH)
        assert out.valid_mask.shape == (batch, 1, HEIGHT, WIDTH)
        assert len(out.targets) == len(out.predictions) == len(out.errors) == num_layers + 1
        for layer in range(num_layers + 1):
            size = (HEIGHT // 2**layer, WIDTH // 2**layer)
            channels = cfg.a_channels(layer)
            assert out.targets[layer].shape == (batch, channels, *size)
            assert out.predictions[layer].shape == (batch, channels, *size)
            assert out.errors[layer].shape == (batch, 2 * channels, *size)
    assert len(state.hidden) == num_layers + 1
    for layer, (h, c) in enumerate(state.hidden):
        assert h.shape == c.shape == (batch, cfg.r_channels(layer), *cfg.r_size(layer))
    assert torch.equal(state.previous_image, left[:, -1])


def test_first_frame_is_its_own_previous_frame() -> None:
    torch.manual_seed(0)
    model = SGANVO(tiny_config())
    left, _ = random_window(1, 2)
    outputs, _ = model.forward_window(left, intrinsics(), torch.tensor([BASELINE]))
    first = outputs[0]
    assert torch.equal(first.pose_vec, torch.zeros(1, 6))
    assert torch.equal(first.t_prev_cur, torch.eye(4)[None])
    assert torch.allclose(first.reconstruction, left[:, 0], atol=1e-4)
    assert not torch.equal(outputs[1].pose_vec, torch.zeros(1, 6))


def test_finest_only_changes_nothing_inference_reads() -> None:
    torch.manual_seed(0)
    model = SGANVO(tiny_config()).eval()
    left, _ = random_window(1, 2)
    states = [model.initial_state(1), model.initial_state(1)]
    with torch.no_grad():
        for t in range(2):
            full, states[0] = model.step(
                left[:, t], states[0], intrinsics(), torch.tensor([BASELINE])
            )
            finest, states[1] = model.step(
                left[:, t], states[1], intrinsics(), torch.tensor([BASELINE]), finest_only=True
            )
    assert len(finest.disparities) == 1
    assert torch.equal(finest.disparities[0], full.disparities[0])
    assert torch.equal(finest.depth, full.depth)
    assert torch.equal(finest.pose_vec, full.pose_vec)
    for (h_full, c_full), (h_finest, c_finest) in zip(
        states[0].hidden, states[1].hidden, strict=True
    ):
        assert torch.equal(h_full, h_finest) and torch.equal(c_full, c_finest)


def test_depth_is_metric_disparity_inverse() -> None:
    torch.manual_seed(0)
    model = SGANVO(tiny_config())
    left, _ = random_window(1, 1)
    out, _ = model.step(left[:, 0], model.initial_state(1), intrinsics(), torch.tensor([0.4]))
    expected = FX * 0.4 / (out.disparities[0] * WIDTH)
    assert torch.allclose(out.depth, expected, rtol=1e-6)


def test_hidden_state_matters() -> None:
    """Frame 0 reaches step 2 only through R and E: step 2's previous image is frame 1."""
    torch.manual_seed(0)
    model = SGANVO(tiny_config()).eval()
    left, _ = random_window(1, 3)
    changed = left.clone()
    changed[:, 0] = torch.rand_like(changed[:, 0])
    with torch.no_grad():
        base, _ = model.forward_window(left, intrinsics(), torch.tensor([BASELINE]))
        other, _ = model.forward_window(changed, intrinsics(), torch.tensor([BASELINE]))
    assert not torch.allclose(base[2].depth, other[2].depth)
    assert not torch.allclose(base[2].pose_vec, other[2].pose_vec)
    assert not torch.allclose(base[2].errors[1], other[2].errors[1])


def test_reset_hidden_keeps_previous_image_and_detach_cuts_graph() -> None:
    torch.manual_seed(0)
    model = SGANVO(tiny_config())
    left, _ = random_window(1, 2)
    _, state = model.forward_window(left, intrinsics(), torch.tensor([BASELINE]))
    assert state.hidden[0][0].requires_grad
    detached = state.detach()
    assert not any(h.requires_grad or c.requires_grad for h, c in detached.hidden)
    assert not any(e.requires_grad for e in detached.errors)
    fresh = model.reset_hidden(state)
    assert isinstance(fresh, SGANVOState)
    assert all(not h.any() and not c.any() for h, c in fresh.hidden)
    assert all(not e.any() for e in fresh.errors)
    assert fresh.previous_image is state.previous_image
    out, _ = model.step(left[:, 0], fresh, intrinsics(), torch.tensor([BASELINE]))
    assert not torch.equal(out.pose_vec, torch.zeros(1, 6))  # a real previous frame


def test_gradients_reach_every_parameter() -> None:
    torch.manual_seed(0)
    cfg = tiny_config(num_layers=2, window=2)
    model, critics = SGANVO(cfg), SGANVOCritics(cfg)
    left, right = random_window(2, 2)
    k, b = intrinsics(2), torch.full((2,), BASELINE)
    outputs, _ = model.forward_window(left, k, b, right)
    weights = LossWeights.preset("lite")
    generator_loss(outputs, left, right, k, b, critics, weights)["total"].backward()
    assert all(p.grad is None for p in critics.parameters())
    critic_loss(outputs, critics, weights)["total"].backward()
    for module in (model, critics):
        for name, param in module.named_parameters():
            assert param.grad is not None, name
            assert bool(param.grad.abs().sum() > 0), name


def test_generator_parts_are_every_part_that_has_weights() -> None:
    """``optim.frozen`` names these: a part missing here could never be kept fixed."""
    model = SGANVO(tiny_config(num_layers=2, window=2))
    assert sorted(GENERATOR_PARTS) == sorted(name for name, _ in model.named_children())


def test_overfits_a_textured_plane() -> None:
    """Stereo plus motion of a plane at 5 m: the loss halves and depth and motion turn metric.

    ``alpha = 0``: without critic updates the adversarial term is no objective to fall.
    """
    torch.manual_seed(0)
    cfg = tiny_config()
    model, critics = SGANVO(cfg), SGANVOCritics(cfg)
    left, right = plane_window(3)
    k, b = intrinsics(), torch.tensor([BASELINE])
    weights = dataclasses.replace(LossWeights.preset("lite"), alpha=0.0)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    history = []
    for _ in range(60):
        outputs, _ = model.forward_window(left, k, b, right)
        loss = generator_loss(outputs, left, right, k, b, critics, weights)["total"]
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        history.append(loss.item())
    assert history[-1] < 0.5 * history[0], history
    depth = outputs[1].depth[..., 4:-4, 8:-8].median().item()
    assert 0.7 * PLANE_DEPTH < depth < 1.5 * PLANE_DEPTH
    forward = outputs[1].pose_vec[0, 2].item()
    assert 0.15 < forward < 0.6  # the camera moved 0.3 m forward per frame


def test_sizes_the_network_cannot_take() -> None:
    model = SGANVO(tiny_config())
    state = model.initial_state(1)
    with pytest.raises(ValueError, match=rf"3, {HEIGHT}, {WIDTH}"):
        model.step(torch.rand(1, 3, 30, 90), state, intrinsics(), torch.tensor([BASELINE]))
    with pytest.raises(ValueError, match="right image"):
        model.step(
            torch.rand(1, 3, HEIGHT, WIDTH),
            state,
            intrinsics(),
            torch.tensor([BASELINE]),
            right=torch.rand(1, 3, 16, 48),
        )
    with pytest.raises(ValueError, match="batch"):
        model.step(
            torch.rand(2, 3, HEIGHT, WIDTH), state, intrinsics(2), torch.full((2,), BASELINE)
        )
    with pytest.raises(ValueError, match="take e.g. 24 or 32"):
        dataclasses.replace(tiny_config(), height=30)
    with pytest.raises(ValueError, match="width 100 is not a positive multiple of 8"):
        dataclasses.replace(tiny_config(), width=100)


def test_non_finite_input_is_rejected() -> None:
    model = SGANVO(tiny_config())
    state = model.initial_state(1)
    image = torch.rand(1, 3, HEIGHT, WIDTH)
    image[0, 1, 5, 7] = float("nan")
    with pytest.raises(ValueError, match="left image contains NaN"):
        model.step(image, state, intrinsics(), torch.tensor([BASELINE]))
    k = intrinsics()
    k[0, 0, 0] = float("inf")
    with pytest.raises(ValueError, match="intrinsics contains NaN or infinite"):
        model.step(torch.rand(1, 3, HEIGHT, WIDTH), state, k, torch.tensor([BASELINE]))
    with pytest.raises(ValueError, match="baseline must be > 0"):
        model.step(torch.rand(1, 3, HEIGHT, WIDTH), state, intrinsics(), torch.tensor([0.0]))


def test_config_dict_round_trip_and_unknown_keys() -> None:
    for name in ("paper", "lite"):
        cfg = SGANVOConfig.preset(name)
        data = json.loads(json.dumps(cfg.to_dict()))  # plain values only
        assert SGANVOConfig.from_dict(data) == cfg
    data = SGANVOConfig().to_dict()
    data["colour"] = 1
    data["depth"] = 2
    with pytest.raises(ValueError, match="unknown SGANVOConfig keys: colour, depth"):
        SGANVOConfig.from_dict(data)
    with pytest.raises(ValueError, match="presets: paper, lite"):
        SGANVOConfig.preset("huge")
    with pytest.raises(ValueError, match="config height must be int, got '128'"):
        SGANVOConfig.from_dict({"height": "128"})
    with pytest.raises(ValueError, match="config pose_channels must be a list of integers"):
        SGANVOConfig.preset("lite", pose_channels=[8.5])


def test_table_v_ablations_are_config_values() -> None:
    for layers, window in ((2, 2), (2, 3), (3, 3)):
        cfg = SGANVOConfig.preset("paper", num_layers=layers, window=window)
        assert (cfg.num_layers, cfg.window, cfg.height, cfg.width) == (layers, window, 128, 416)
        model = SGANVO(cfg)
        assert len(model.cells) == layers + 1
        assert len(SGANVOCritics(cfg)) == layers + 1


@pytest.mark.parametrize("size", [(128, 416), (32, 104), (16, 52), (2, 7)])
def test_critic_scores_maps_of_every_layer(size: tuple[int, int]) -> None:
    critic = Critic(5)
    score = critic(torch.rand(3, 5, *size))
    assert score.shape == (3,)
    assert bool(torch.isfinite(score).all())


def test_max_pool_2x2_equals_torch_pooling_on_even_and_odd_sizes():
    for shape in ((1, 8, 128, 416), (2, 3, 7, 9)):
        x = torch.randn(*shape, generator=torch.Generator().manual_seed(0))
        assert torch.equal(max_pool_2x2(x), F.max_pool2d(x, 2))
