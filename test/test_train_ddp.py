"""``torchrun`` with two CPU processes: gloo DDP keeps both ranks' weights identical."""

import json
import subprocess

import torch
from train_testkit import PYTHON, make_drives, subprocess_env, tiny_config, write_config

from sganvo_ros.train.logging_sinks import read_scalars

# Each rank runs the trainer as sganvo-train would, then dumps what it ended with.
RANK_SCRIPT = """
import json, sys, torch
from sganvo_ros.train.config import load_config
from sganvo_ros.train.distributed import init_distributed, shutdown_distributed
from sganvo_ros.train.trainer import Trainer

config = load_config(sys.argv[1])
context = init_distributed(config.device)
trainer = Trainer(config, context=context)
seen = [batch["index"][:, 0].tolist() for batch in trainer.windows.epoch(0)]
result = trainer.run()
torch.save(
    {"model": trainer.model.state_dict(), "critics": trainer.critics.state_dict()},
    f"{config.out}/rank{context.rank}.pt",
)
with open(f"{config.out}/rank{context.rank}.json", "w") as f:
    json.dump({"iteration": result.iteration, "windows": seen}, f)
shutdown_distributed()
"""


def test_two_cpu_ranks_end_with_identical_weights(tmp_path):
    drives = make_drives(tmp_path / "drives")
    out = tmp_path / "run"
    config = tiny_config(drives, out, data={"batch_size": 2, "val_bags": []})
    config["optim"] = {"max_iterations": 4, "critic_steps": 1}
    config_path = write_config(tmp_path / "c.yaml", config)
    script = tmp_path / "rank.py"
    script.write_text(RANK_SCRIPT)
    command = [
        PYTHON, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
        str(script), str(config_path),
    ]  # fmt: skip
    done = subprocess.run(
        command, env=subprocess_env(), capture_output=True, text=True, timeout=240
    )
    assert done.returncode == 0, done.stderr[-3000:]

    ranks = [torch.load(out / f"rank{r}.pt", weights_only=True) for r in (0, 1)]
    for part in ("model", "critics"):
        for name, tensor in ranks[0][part].items():
            assert torch.equal(tensor, ranks[1][part][name]), f"{part}.{name}"
    infos = [json.loads((out / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert infos[0]["iteration"] == infos[1]["iteration"] == 4
    windows = [{w for batch in info["windows"] for w in batch} for info in infos]
    assert windows[0] and windows[1] and not windows[0] & windows[1]

    # Rank 0 alone logs and checkpoints: each step is in the CSV once.
    assert (out / "last.pt").exists()
    steps = [s for s, _ in read_scalars(out / "scalars.csv")["train/g_total"]]
    assert steps == [1, 2, 3, 4]
