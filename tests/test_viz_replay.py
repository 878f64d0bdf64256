"""``l2o eval --record`` and the replay of recorded states; the scene's drawing helpers."""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from l2o.config import ConfigError
from l2o.viz.recorded import read_states, row_key, write_states
from l2o.viz.replay import pick_rows
from l2o.viz.scene import mats_to_wxyz, path_points

ROOT = Path(__file__).resolve().parents[1]


def test_states_file_round_trip(tmp_path):
    a, b = torch.randn(2, 5, 4), torch.randn(2, 5, 4)
    rows = [
        {"method": "mppi", "num_samples": 8, "states": a},
        {"method": "cem", "num_samples": 8, "states": b},
    ]
    path = write_states(rows, tmp_path)
    assert all("states" not in r for r in rows)  # moved out of the JSON rows
    got = read_states(tmp_path / "eval.json", {"states_file": path.name})
    assert torch.equal(got[row_key("mppi", 8)], a) and torch.equal(got[row_key("cem", 8)], b)
    assert read_states(tmp_path / "eval.json", {}) == {}


def test_pick_rows():
    results = {
        "rows": [{"method": m, "num_samples": n} for n in (64, 16) for m in ("mppi", "cem", "l2o")]
    }
    key = [(r["method"], r["num_samples"]) for r in pick_rows(results, None, None)]
    assert key == [("mppi", 64), ("cem", 64)]
    key = [(r["method"], r["num_samples"]) for r in pick_rows(results, ["l2o", "mppi"], 16)]
    assert key == [("l2o", 16), ("mppi", 16)]
    with pytest.raises(ConfigError, match="no row"):
        pick_rows(results, ["mppi", "dial"], 16)


def test_path_points_keep_the_ends():
    assert path_points(5).tolist() == [0, 1, 2, 3, 4]
    idx = path_points(101, most=32)
    assert len(idx) == 32 and idx[0] == 0 and idx[-1] == 100
    assert (idx[1:] > idx[:-1]).all()


def test_mats_to_wxyz_matches_scipy():
    from scipy.spatial.transform import Rotation

    rot = Rotation.random(6, random_state=0)
    got = mats_to_wxyz(rot.as_matrix().reshape(2, 3, 3, 3))
    want = rot.as_quat()[:, [3, 0, 1, 2]].reshape(2, 3, 4)  # scipy: (x, y, z, w)
    # q and -q are the same rotation
    assert np.allclose(np.abs((got * want).sum(-1)), 1.0, atol=1e-12)


@pytest.mark.slow
def test_recorded_replay_matches_recomputed_episode(tmp_path):
    """The states ``l2o eval --record`` writes are those a replay recomputes for the same
    episode (episodes do not depend on batching), and the replay shows them."""
    pytest.importorskip("viser")
    from l2o.cli import main
    from l2o.viz.replay import ReplayViewer

    out = tmp_path / "eval"
    methods = "eval.methods={mppi: {}, cem: {update: {name: cem}}}"
    args = ["eval", "cartpole", methods, "--samples", "8", "--episodes", "3"]
    assert main([*args, "--record", "--no-progress", "--out", str(out)]) == 0
    results = json.loads((out / "eval.json").read_text())
    states = read_states(out / "eval.json", results)
    assert set(states) == {"mppi/N=8", "cem/N=8"}
    assert states["mppi/N=8"].shape[:2] == (3, 201)  # cartpole: 200 steps
    viewer = ReplayViewer(out / "eval.json", 2, port=0).start()
    try:
        end = time.monotonic() + 120
        while not all(r.done for r in viewer.runners):
            assert time.monotonic() < end, "replay never finished recomputing"
            time.sleep(0.5)
        assert [r.label for r in viewer.runners] == ["mppi N=8", "cem N=8"]
        for i in range(2):
            assert viewer.deviation(i) < 1e-4
        _, snaps = viewer.latest()
        assert torch.equal(snaps[1].state, states["cem/N=8"][2, 0])
    finally:
        viewer.stop()


def test_docs_rates_table_is_the_results_file():
    """docs/viewer.md's rates table is what ``tools/viz_rates.py --table`` prints."""
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import viz_rates
    finally:
        sys.path.pop(0)
    data = json.loads((ROOT / "results/viz/rates.json").read_text())
    docs = (ROOT / "docs/viewer.md").read_text()
    assert viz_rates.table(data) in docs
    assert re.search(re.escape(data["date"][:10]), docs)
