"""``lanekeep replay``: one run of a sweep again, on the FMUs, as its row says."""

from __future__ import annotations

import pandas as pd
import pytest

from lanekeep import cli
from lanekeep.study.sweep import plan, run_one

#: builds the native FMUs (session fixture) and runs them: the slow suite
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sweep_file(flavor_fmus, tmp_path_factory):
    """Two runs of a small plan (PD + barrier, which leaves the road on some draws) as a
    sweep's single Parquet file, and the folder of the FMUs that ran them."""
    pair = flavor_fmus["native"]
    specs = plan("paper", 2, seed=11, controllers=["preview", "pd_barrier"])
    rows = [run_one(s, pair["controller"], pair["plant"]) for s in specs[:3]]
    path = tmp_path_factory.mktemp("replay") / "runs.parquet"
    pd.DataFrame(rows).to_parquet(path, index=False)
    return path, pair["controller"].parent, rows


def test_replay_gives_the_row_bit_for_bit(sweep_file, tmp_path, capsys):
    path, fmus, rows = sweep_file
    code = cli.main(["replay", str(path), "2", "--fmus", str(fmus), "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "as in the sweep's row" in out and "NOT" not in out
    rec = pd.read_csv(tmp_path / "run-2.csv")
    assert rec["true_e_y"].abs().max() == pytest.approx(rows[2]["peak_e_y"], rel=1e-12)
    assert (tmp_path / "run-2.png").stat().st_size > 10_000
    assert "WARNING" not in err                        # the FMUs' messages stay quiet


def test_replay_of_a_run_that_is_not_there(sweep_file, tmp_path, capsys):
    path, fmus, _ = sweep_file
    code = cli.main(["replay", str(path), "99", "--fmus", str(fmus), "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("lanekeep: error: ") and "no run 99" in err, err
    assert not any(tmp_path.iterdir())
