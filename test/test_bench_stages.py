"""``bench/odometer_stages.py`` runs every stage over one drive and tabulates each."""

import sys
from pathlib import Path

from vo_testkit import make_checkpoint

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import odometer_stages  # noqa: E402


def test_every_stage_gets_a_row_of_finite_figures(tmp_path, capsys):
    checkpoint = make_checkpoint(tmp_path / "tiny.pt")
    odometer_stages.main(["--frames", "4", "--checkpoint", str(checkpoint)])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")]
    body = rows[1:]  # the header, then one row a stage (the separator starts with "|-")
    assert [row.split(" | ")[0][2:] for row in body] == list(odometer_stages.STAGES)
    for row in body:
        cells = row.strip("| ").split(" | ")[1:]
        ms_mean, ms_p95, ahead, work, ate, abs_rel = (float(cells[i]) for i in (0, 1, 2, 3, 6, 7))
        assert 0 < ms_mean <= ms_p95 and ate >= 0 and 0 < abs_rel < 10
        assert ahead >= 0 and work >= ms_mean - 0.1  # the work is the frame's and what ran ahead
