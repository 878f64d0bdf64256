"""l2o.checkpoint: one format, atomic writes, loading that never runs code, old files."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from l2o import checkpoint as ckpt
from l2o.api import build_controller
from l2o.config import ConfigError
from l2o.eval.provenance import numerics_key
from l2o.samplers.learned import LearnedSampler, load_samples, save_samples
from l2o.updates.learned import (
    LearnedConfig,
    LearnedUpdate,
    NetSpec,
    UpdateNet,
    load_checkpoint,
    save_checkpoint,
)

FIXTURES = Path(__file__).parent / "fixtures"


class _Exploit:
    """Unpickling this opens (creates) ``marker``: a stand-in for arbitrary code."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def crafted_checkpoint(path: Path, marker: Path) -> Path:
    """A file that looks like a learned-update checkpoint and runs code when unpickled."""
    net = UpdateNet(NetSpec(8, 1, 4, hidden=4))
    payload = {
        "format": "l2o-learned-update/1",
        "plugin": "learned",
        "meta": {"horizon": 8, "action_dim": 1, "num_samples": 4, "hidden": 4},
        "model": net.state_dict(),
        "payload": _Exploit(marker),
    }
    torch.save(payload, path)
    return path


def test_crafted_pickle_is_live_under_unrestricted_unpickling(tmp_path):
    # The payload really runs code: what weights_only=True must stop.
    marker = tmp_path / "ran"
    path = crafted_checkpoint(tmp_path / "evil.pt", marker)
    torch.load(path, weights_only=False)
    assert marker.exists()


def test_crafted_pickle_as_update_checkpoint_is_refused_without_running(tmp_path):
    marker = tmp_path / "ran"
    path = crafted_checkpoint(tmp_path / "evil.pt", marker)
    raw = {
        "task": {"name": "cartpole", "episode_length": 5, "hold_steps": 5},
        "controller": {"num_samples": 4, "horizon": 8},
        "update": {"name": "learned", "checkpoint": str(path)},
    }
    with pytest.raises(ConfigError) as err:
        build_controller(raw)
    message = str(err.value)
    assert "\n" not in message
    assert str(path) in message and message.startswith("update.checkpoint:")
    assert not marker.exists()


def test_crafted_pickle_as_sampler_checkpoint_is_refused_without_running(tmp_path):
    marker = tmp_path / "ran"
    path = crafted_checkpoint(tmp_path / "evil.pt", marker)
    with pytest.raises(ConfigError, match="sampler.checkpoint"):
        load_samples(path)
    assert not marker.exists()


def test_save_writes_one_format_with_version_and_kind(tmp_path):
    path = ckpt.save({"x": torch.arange(3)}, tmp_path / "a" / "b.pt", "sampler")
    data = torch.load(path, weights_only=True)
    assert (data["format"], data["version"], data["kind"]) == (ckpt.FORMAT, ckpt.VERSION, "sampler")
    assert torch.equal(ckpt.load(path, "sampler")["x"], torch.arange(3))
    assert [p.name for p in path.parent.iterdir()] == ["b.pt"]  # no temporary left behind


def test_load_refuses_another_kind_a_newer_version_and_a_missing_file(tmp_path):
    path = ckpt.save({}, tmp_path / "s.pt", "sampler")
    with pytest.raises(ConfigError, match="is not an l2o update checkpoint"):
        ckpt.load(path, "update", "update.checkpoint")
    newer = ckpt.atomic_save(
        {**ckpt.header("sampler"), "version": ckpt.VERSION + 1}, tmp_path / "n.pt"
    )
    with pytest.raises(ConfigError, match="version"):
        ckpt.load(newer, "sampler")
    with pytest.raises(ConfigError, match="file not found"):
        ckpt.load(tmp_path / "none.pt", "sampler", "sampler.checkpoint")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ConfigError, match="cannot read"):
        ckpt.read(tmp_path / "junk.pt", "update.checkpoint")


#: The machine the old update checkpoint's outputs were computed on (``numerics_key``).
FIXTURE_NUMERICS = "GenuineIntel AVX512 torch 2.13.0+cpu"


def test_old_update_checkpoint_loads_bit_identically():
    """A file written by the rule module before l2o.checkpoint (stored with the outputs
    that code computed on fixed inputs) loads the same weights and reproduces the outputs:
    exactly on the machine they were computed on, to float rounding where torch's BLAS
    runs other kernels (another CPU vendor; l2o.eval.provenance's docstring)."""
    path = FIXTURES / "learned_update_v0.pt"
    old = torch.load(path, weights_only=True)
    assert old["format"] == "l2o-learned-update/1"
    rule = LearnedUpdate(LearnedConfig(checkpoint=str(path)), 4, 3, 1)
    for name, tensor in rule.net.state_dict().items():
        assert torch.equal(tensor, old["model"][name]), name
    io = torch.load(FIXTURES / "learned_update_v0_io.pt", weights_only=True)
    with torch.no_grad():
        new_mean, _ = rule.net.from_candidates(io["mean"], io["cov"], io["costs"], io["candidates"])
    if numerics_key() == FIXTURE_NUMERICS:
        assert torch.equal(new_mean, io["new_mean"])
    else:
        torch.testing.assert_close(new_mean, io["new_mean"], rtol=1e-5, atol=1e-6)
    assert load_checkpoint(path)["iteration"] == 3


def test_old_sampler_checkpoint_loads():
    path = FIXTURES / "learned_sampler_v0.pt"
    assert torch.load(path, weights_only=True)["format"] == "l2o-learned-sampler/1"
    fresh = LearnedSampler(
        LearnedSampler.make_config({"init": {"name": "halton", "scramble": False}}), 3, 6, 1
    )  # what the file holds
    loaded = LearnedSampler(LearnedSampler.make_config({"checkpoint": str(path)}), 2, 6, 1)
    assert torch.equal(loaded.knots, fresh.knots[:2])


def test_sampler_round_trip_in_the_new_format(tmp_path):
    s = LearnedSampler(LearnedSampler.make_config({}), 3, 6, 1)
    path = save_samples(s, tmp_path / "M3" / "k.pt")
    assert ckpt.kind_of(torch.load(path, weights_only=True)) == "sampler"
    template = str(tmp_path / "M{num_samples}" / "k.pt")
    loaded = LearnedSampler(LearnedSampler.make_config({"checkpoint": template}), 3, 6, 1)
    assert torch.equal(loaded.knots, s.knots)


def _learner_file(root: Path, m: int, candidates: int, horizon: int = 8) -> Path:
    """A trainer's ``M{m}/final.pt`` for a controller with ``candidates`` candidates."""
    net = UpdateNet(NetSpec(horizon, 1, candidates, hidden=4, sequence_inputs=1))
    return save_checkpoint(net, root / f"M{m}" / "final.pt", "learned", learner_samples=m)


def test_num_samples_token_is_the_learners_sample_count_with_include_best(tmp_path):
    """``{num_samples}`` names the learner's M (the run folder M{m}), not the N' = M + 2
    candidates its rule receives with include_mean and include_best on; M{N'} of the same
    run (the learner for N' samples) is not picked."""
    m2 = _learner_file(tmp_path, 2, 4)
    _learner_file(tmp_path, 4, 6)
    raw = {
        "task": {"name": "cartpole", "episode_length": 5, "hold_steps": 5},
        "controller": {"num_samples": 2, "horizon": 8, "include_mean": True, "include_best": True},
        "update": {"name": "learned", "checkpoint": str(tmp_path / "M{num_samples}" / "final.pt")},
    }
    ctrl = build_controller(raw)
    assert ctrl.update_rule.checkpoint_path == m2
    raw["controller"]["num_samples"] = 4
    assert build_controller(raw).update_rule.checkpoint_path == tmp_path / "M4" / "final.pt"


def test_num_samples_token_without_a_matching_file_names_the_tries(tmp_path):
    template = str(tmp_path / "M{num_samples}" / "final.pt")
    with pytest.raises(ConfigError, match="file not found") as err:
        LearnedUpdate(LearnedConfig(checkpoint=template), 4, 8, 1)
    assert str(tmp_path / "M2" / "final.pt") in str(err.value)
