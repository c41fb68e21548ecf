"""The training config: paper defaults, YAML files, strict keys, command-line overrides."""

from pathlib import Path

import pytest
import yaml

from sganvo_ros.train.cli import build_parser, config_from_args, main
from sganvo_ros.train.config import (
    ConfigError,
    TrainConfig,
    apply_overrides,
    load_config,
    save_config,
)
from sganvo_ros.train.trainer import lr_multiplier

REPO = Path(__file__).resolve().parents[1]


def test_defaults_are_the_papers():
    config = TrainConfig()
    model = config.model.build()
    assert (model.width, model.height, model.window, model.num_layers) == (416, 128, 3, 2)
    assert config.optim.lr == 1e-4 and config.optim.betas == [0.9, 0.999]
    assert config.optim.epochs == 30
    assert (config.optim.lr_decay_fraction, config.optim.lr_decay_factor) == (0.2, 0.5)
    losses = config.losses
    assert (losses.alpha, losses.beta, losses.gamma, losses.lambda_d) == (1e-4, 1.0, 0.1, 10.0)
    assert config.data.augment.enabled
    assert config.device == "auto"


def test_lr_halves_every_fifth_of_the_run():
    def factor(iteration):
        return lr_multiplier(iteration, total_iterations=100, fraction=0.2, factor=0.5)

    assert [factor(i) for i in (0, 19, 20, 39, 40, 99)] == [1, 1, 0.5, 0.5, 0.25, 0.0625]


def test_shipped_yaml_files_load():
    paper = load_config(REPO / "config" / "train.yaml")
    defaults = TrainConfig().to_dict()
    for section in ("model", "optim", "losses", "checkpoint", "validation"):
        assert paper.to_dict()[section] == defaults[section], section
    assert paper.data.augment == TrainConfig().data.augment
    lite = load_config(REPO / "config" / "train_lite.yaml")
    assert lite.model.preset == "lite"
    lite.model.build()
    # validation scores in float32 on every machine, whatever the node's auto precision
    assert paper.validation.odometer.network_precision == "float32"
    assert lite.validation.odometer.network_precision == "float32"


def test_round_trip_through_yaml(tmp_path):
    config = apply_overrides(TrainConfig(), ["optim.lr=3e-4", "data.bags=[a, b]"])
    save_config(config, tmp_path / "c.yaml")
    again = load_config(tmp_path / "c.yaml")
    assert again == config
    assert again.optim.lr == 3e-4 and again.data.bags == ["a", "b"]


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("learning_rate: 1\n", "learning_rate"),
        ("optim: {lrr: 1.0e-4}\n", "optim.lrr"),
        ("data: {augment: {enabled: true, flip: 1}}\n", "flip"),
        ("losses: {alpha: 1.0, zeta: 2}\n", "zeta"),
        ("model: {preset: lite, overrides: {widht: 64}}\n", "widht"),
    ],
)
def test_unknown_keys_are_named(tmp_path, text, named):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=named) as info:
        load_config(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("optim: {lr: fast}\n", "optim.lr"),
        ("optim: {epochs: 0}\n", "optim.epochs"),
        ("data: {bags: one.mcap}\n", "data.bags"),
        ("device: tpu\n", "device"),
        ("validation: {best_metric: a1}\n", "validation.best_metric"),
        ("model: {preset: huge}\n", "huge"),
        ("optim: [1, 2]\n", "optim"),
        ("data: {input_fit: stretch}\n", "validation.odometer.input_fit"),
        ("data: {input_fit: letterbox}\n", r"data.input_fit \(crop or stretch\)"),
        ("optim: {frozen: [pose]}\n", r"optim.frozen \(some of cells, .*pose_net, not all\)"),
        (
            "optim: {frozen: [cells, a_units, a_hat_units, depth_net, pose_net]}\n",
            "optim.frozen",
        ),
    ],
)
def test_bad_values_are_named(tmp_path, text, named):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=named):
        load_config(path)


def test_flags_override_the_yaml(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text(
        yaml.safe_dump({"data": {"bags": ["yaml.mcap"]}, "optim": {"epochs": 5}, "seed": 1})
    )
    args = build_parser().parse_args(
        [
            "--config", str(path),
            "--bags", "a.mcap", "b.mcap",
            "--val-bags", "v.mcap",
            "--val-kitti", "/data/kitti:09",
            "--out", "runs/x",
            "--epochs", "7",
            "--seed", "3",
            "--set", "optim.lr=2e-4",
            "--set", "model.overrides.width=320",
        ]
    )  # fmt: skip
    config = config_from_args(args)
    assert config.data.bags == ["a.mcap", "b.mcap"]
    assert config.data.val_bags == ["v.mcap"]
    assert (config.data.val_kitti[0].path, config.data.val_kitti[0].sequence) == (
        "/data/kitti",
        "09",
    )
    assert (config.out, config.optim.epochs, config.seed) == ("runs/x", 7, 3)
    assert config.optim.lr == 2e-4
    assert config.model.build().width == 320


def test_cli_reports_bad_config_in_one_line(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text("optim: {lrr: 1}\n")
    assert main(["--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "optim.lrr" in err and err.count("\n") == 1
    assert main(["--set", "optim.nope=1", "--print-config"]) == 2
    assert "optim.nope" in capsys.readouterr().err
    assert main(["--config", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml" in capsys.readouterr().err


def test_print_config_is_loadable_yaml(capsys, tmp_path):
    assert main(["--print-config", "--bags", "x.mcap"]) == 0
    printed = capsys.readouterr().out
    (tmp_path / "printed.yaml").write_text(printed)
    assert load_config(tmp_path / "printed.yaml").data.bags == ["x.mcap"]
