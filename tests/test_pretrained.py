"""Shipped learners: safetensors checkpoints, package data, and ``l2o eval --pretrained``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import yaml

from l2o import checkpoint as ckpt
from l2o import pretrained
from l2o.api import build_controller
from l2o.cli import main
from l2o.config import ConfigError
from l2o.eval.provenance import numerics_key
from l2o.updates.learned import NetSpec, UpdateNet, save_checkpoint

ROOT = Path(__file__).resolve().parents[1]
#: The committed eval of the shipped Cartpole learner (150 test episodes, N = 8, 4, 2).
RESULTS = ROOT / "results" / "cartpole" / "l2o_pretrained" / "eval.json"
#: The committed eval of the shipped Franka Reacher learner (150 test episodes, N = 4).
REACHER_RESULTS = ROOT / "results" / "franka_reacher" / "l2o_pretrained" / "eval.json"
#: Each shipped learner: its sample counts, and words its model card must hold (task
#: version, training command, committed results folder).
SHIPPED = {
    "cartpole_l2o": ([2, 4, 8], ("cartpole-v1", "train cartpole_l2o", "results/cartpole")),
    "franka_reacher_l2o": (
        [2, 4, 8, 16, 32, 64],
        ("franka_reacher-v2", "train franka_reacher_l2o", "results/franka_reacher"),
    ),
    "franka_obstacles_l2o": (
        [16, 32, 64],
        ("franka_obstacles-v1", "train franka_obstacles_l2o", "results/franka_obstacles"),
    ),
}


def _torch_run(root: Path) -> Path:
    """A two-learner training run as a trainer leaves it: learned.yaml and M{m}/final.pt."""
    samples = {}
    for m in (4, 2):
        net = UpdateNet(NetSpec(8, 1, m + 2, hidden=4, sequence_inputs=1))
        with torch.no_grad():
            for p in net.parameters():
                p.normal_()
        save_checkpoint(net, root / f"M{m}" / "final.pt", "learned", learner_samples=m)
        ckpt.atomic_save(
            {**ckpt.read(root / f"M{m}" / "final.pt"), "optimizer": {"lr": torch.ones(2)}},
            root / f"M{m}" / "final.pt",
        )
        samples[m] = {"config": {"update": {"name": "learned", "checkpoint": f"M{m}/final.pt"}}}
    (root / "learned.yaml").write_text(yaml.safe_dump({"samples": samples}))
    return root


def recorded_numerics(results: dict) -> str:
    """The numerics key (``l2o.eval.provenance.numerics_key``) of the machine an eval ran
    on: its provenance's, or for an eval written before the key was recorded, the key of
    the Intel Xeon (AVX-512) machine the committed evals ran on, checked by its CPU name."""
    prov = results["provenance"]
    if "numerics" in prov:
        return prov["numerics"]
    assert prov["cpu"].startswith("Intel(R) Xeon(R)"), prov["cpu"]
    return f"GenuineIntel AVX512 torch {prov['packages']['torch']}"


def assert_same_flags(got: dict, expected: dict, results: dict) -> None:
    """``got`` and ``expected`` (``{num_samples: per-episode flags}``) are the same flag for
    flag where this machine's numerics are those the committed eval ran with; elsewhere
    (another CPU vendor: torch's BLAS rounds differently, and a marginal learner's closed
    loop turns that into other episodes) the same counts up to chance: McNemar's exact
    test on the episodes that differ keeps p >= 0.01 at every sample count."""
    if numerics_key() == recorded_numerics(results):
        assert got == expected
        return
    from scipy.stats import binomtest

    assert got.keys() == expected.keys()
    for m, flags in expected.items():
        lost = sum(e and not g for e, g in zip(flags, got[m]))
        won = sum(g and not e for e, g in zip(flags, got[m]))
        p = binomtest(lost, lost + won).pvalue if lost + won else 1.0
        assert p >= 0.01, f"M={m}: {sum(got[m])} vs {sum(flags)} solved, McNemar p = {p:.2g}"


def test_safetensors_holds_the_same_tensors_and_metadata(tmp_path):
    run = _torch_run(tmp_path / "run")
    learned = pretrained.export_run(run, tmp_path / "ship")
    entries = yaml.safe_load(learned.read_text())["samples"]
    assert {m: e["config"]["update"]["checkpoint"] for m, e in entries.items()} == {
        4: "M4.safetensors",
        2: "M2.safetensors",
    }
    for m in (4, 2):
        source = ckpt.read(run / f"M{m}" / "final.pt")
        shipped = ckpt.load(tmp_path / "ship" / f"M{m}.safetensors", "update")
        assert "optimizer" not in shipped  # training state stays out of a shipped file
        assert shipped["meta"] == source["meta"] and shipped["learner_samples"] == m
        assert shipped.keys() == source.keys() - {"optimizer"}
        for name, tensor in source["model"].items():
            assert shipped["model"][name].dtype == tensor.dtype
            assert torch.equal(shipped["model"][name], tensor), name
    # The same controller from either file: the same first action.
    raw = {
        "task": {"name": "cartpole", "episode_length": 5, "hold_steps": 5},
        "controller": {"num_samples": 2, "horizon": 8, "include_mean": True, "include_best": True},
    }
    actions = []
    for path in (run / "M2" / "final.pt", tmp_path / "ship" / "M2.safetensors"):
        ctrl = build_controller({**raw, "update": {"name": "learned", "checkpoint": str(path)}})
        td = ctrl.reset(batch_size=3)
        td["state"] = torch.tensor([[0.0, 0.0, 3.0, 0.0], [0.1, 0.0, 2.0, 0.5], [0, 0, 1, 0]])
        actions.append(ctrl(td)["action"])
    assert torch.equal(actions[0], actions[1])


def test_half_precision_export_rounds_the_layers_only(tmp_path):
    run = _torch_run(tmp_path / "run")
    pretrained.export_run(run, tmp_path / "f32")
    pretrained.export_run(run, tmp_path / "f16", layers="float16")
    source = ckpt.read(run / "M4" / "final.pt")["model"]
    shipped = ckpt.load(tmp_path / "f16" / "M4.safetensors", "update")
    assert shipped["stored_layers"] == "float16"
    layers = [k for k in source if k.startswith(pretrained.LAYER_PREFIX)]
    assert layers and len(layers) < len(source)  # the statistics are not layers
    for name, tensor in source.items():
        if name in layers:  # rounded once to float16, nothing else
            assert shipped["model"][name].dtype == torch.float16
            assert torch.equal(shipped["model"][name], tensor.half()), name
        else:
            assert torch.equal(shipped["model"][name], tensor), name
    # The rule loads it as a float32 network holding the rounded weights.
    from l2o.updates.learned import net_from_checkpoint

    net = net_from_checkpoint(shipped)
    for name, tensor in net.state_dict().items():
        assert tensor.dtype == torch.float32
        expected = source[name].half().float() if name in layers else source[name]
        assert torch.equal(tensor, expected), name
    with pytest.raises(ConfigError, match="layers: 'int8' is not valid"):
        pretrained.export_run(run, tmp_path / "x", layers="int8")


def test_foreign_safetensors_and_unshipped_presets_are_refused(tmp_path, capsys):
    from safetensors.torch import save_file

    save_file({"w": torch.zeros(2)}, str(tmp_path / "x.safetensors"))
    with pytest.raises(ConfigError, match="no 'l2o' metadata"):
        ckpt.load(tmp_path / "x.safetensors", "update", "update.checkpoint")
    (tmp_path / "bad.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(ConfigError, match="cannot read .* as safetensors"):
        ckpt.load(tmp_path / "bad.safetensors", "update", "update.checkpoint")
    assert main(["eval", "cartpole_l2o", "--pretrained", "nosuch", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--pretrained: no shipped learner for 'nosuch'; shipped: cartpole_l2o, " in err
    assert main(["eval", "cartpole", "--pretrained", "cartpole_l2o", "--no-progress"]) == 2
    assert "no eval.methods.l2o" in capsys.readouterr().err


def test_the_shipped_learners_fit_the_package():
    assert set(SHIPPED) <= set(pretrained.available())
    files = [
        p for name in pretrained.available() for p in pretrained.pretrained_dir(name).iterdir()
    ]
    assert sum(p.stat().st_size for p in files) < 60e6  # every shipped learner together
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert '"pretrained/*/*"' in pyproject  # shipped in the wheel


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_the_shipped_learner_is_package_data_with_a_model_card(name):
    counts, words = SHIPPED[name]
    folder = pretrained.pretrained_dir(name)
    entries = yaml.safe_load((folder / "learned.yaml").read_text())["samples"]
    assert sorted(entries) == counts
    for m, entry in entries.items():
        data = ckpt.load(folder / entry["config"]["update"]["checkpoint"], "update")
        assert data.get("learner_samples", m) == m
    card = (folder / "README.md").read_text()
    for word in words:
        assert word in card, word


def test_the_reacher_learners_are_the_presets_networks():
    """The shipped networks are the ones the preset's recipe builds, one per learner count:
    each spec is the preset's learner (width, dropout, cost scaling) over the task's horizon
    and 7 joints, for M samples plus the shifted-mean and previous-best candidates; the
    layers are stored as float16, the statistics as float32, and the weights load."""
    from l2o.api import experiment_config
    from l2o.updates.learned import net_from_checkpoint

    config = experiment_config("franka_reacher_l2o")
    folder = pretrained.pretrained_dir("franka_reacher_l2o")
    learner, counts = config.train["learner"], config.train["learner_samples"]
    assert sorted(counts) == [2, 4, 8, 16, 32, 64]
    assert config.eval["methods"]["l2o"].get("samples") is None  # --pretrained runs them all
    for m in counts:
        data = ckpt.load(folder / f"M{m}.safetensors", "update")
        meta = data["meta"]
        assert (meta["hidden"], meta["dropout"], meta["cost_norm"]) == (
            learner["hidden"],
            learner["dropout"],
            learner["cost_norm"],
        )
        assert (meta["horizon"], meta["action_dim"]) == (config.controller["horizon"], 7)
        assert meta["num_samples"] == m + 2 and meta["gated"] and meta["sequence_inputs"] == 1
        assert data["stored_layers"] == "float16"
        for name, tensor in data["model"].items():
            half = name.startswith(pretrained.LAYER_PREFIX)
            assert tensor.dtype == (torch.float16 if half else torch.float32), name
        net_from_checkpoint(data)  # strict: every tensor of its spec, of its shape
        spec = NetSpec(
            30, 7, m + 2, hidden=learner["hidden"], cost_norm="minmax", sequence_inputs=1
        )
        shapes = {k: tuple(t.shape) for k, t in UpdateNet(spec).state_dict().items()}
        assert {k: tuple(t.shape) for k, t in data["model"].items()} == shapes


def test_pretrained_reproduces_the_committed_per_episode_flags(tmp_path):
    """The committed 150-episode eval's learner rows, rerun from the shipped files, flag for
    flag (on another CPU vendor, up to chance: :func:`assert_same_flags`). All 150 episodes run as one batch, as committed: the first 6 alone, as a batch of
    6, ended differently in two 2-sample episodes."""
    committed = json.loads(RESULTS.read_text())
    out = tmp_path / "again"
    args = ["eval", "cartpole_l2o", "--pretrained", "--methods", "l2o", "--no-progress"]
    episodes = committed["rows"][0]["episodes"]
    assert main([*args, f"eval.episodes={episodes}", "--out", str(out)]) == 0
    again = json.loads((out / "eval.json").read_text())
    assert again["pretrained"] == committed["pretrained"]  # the same files, by hash
    expected = {
        r["num_samples"]: r["success_per_episode"]
        for r in committed["rows"]
        if r["method"] == "l2o"
    }
    got = {r["num_samples"]: r["success_per_episode"] for r in again["rows"]}
    assert_same_flags(got, expected, committed)


def test_pretrained_reacher_reproduces_the_committed_flags_of_its_first_episodes(tmp_path):
    """The shipped Franka Reacher learners at 8 and 2 samples, rerun on the first 16 of the
    committed eval's 150 test episodes, flag for flag (or up to chance, as above; with some of them solved, so the
    check sees both outcomes)."""
    committed = json.loads(REACHER_RESULTS.read_text())
    n = 16
    out = tmp_path / "again"
    args = ["eval", "franka_reacher_l2o", "--pretrained", "--methods", "l2o", "--no-progress"]
    assert main([*args, "--samples", "8,2", f"eval.episodes={n}", "--out", str(out)]) == 0
    again = json.loads((out / "eval.json").read_text())
    assert again["pretrained"] == committed["pretrained"]  # the same files, by hash
    expected = {
        r["num_samples"]: r["success_per_episode"][:n]
        for r in committed["rows"]
        if r["method"] == "l2o" and r["num_samples"] in (8, 2)
    }
    got = {r["num_samples"]: r["success_per_episode"] for r in again["rows"]}
    assert 0 < sum(expected[8]) < n  # both outcomes among the rerun episodes
    assert_same_flags(got, expected, committed)


#: The committed 150-episode evals of the shipped Franka Obstacles learner (N = 64, 32, 16).
OBSTACLES = ROOT / "results" / "franka_obstacles"
#: Its splits with a committed eval of the shipped files (test, three obstacles, mismatch).
EVALS = ("l2o_pretrained", "l2o_pretrained_generalization", "l2o_pretrained_mismatch")


def test_the_obstacles_learner_is_the_presets_recipe():
    """The shipped Franka Obstacles networks are what the franka_obstacles_l2o preset trains
    (learned_residual, orthogonal correction, width 1024, one per learner count, for the
    task's horizon and the arm's 7 joints, imitating the 512-sample expert), they load into
    that network, and the committed evals ran exactly these files."""
    from l2o.api import load_config

    preset = load_config("franka_obstacles_l2o")
    train, learner = preset["train"], preset["train"]["learner"]
    folder = pretrained.pretrained_dir("franka_obstacles_l2o")
    assert sum(p.stat().st_size for p in folder.glob("*.safetensors")) <= 25e6
    every = pretrained.PRETRAINED_DIR.glob("*/*.safetensors")
    assert sum(p.stat().st_size for p in every) <= 60e6  # all shipped learners together
    entries = yaml.safe_load((folder / "learned.yaml").read_text())["samples"]
    assert sorted(entries) == sorted(train["learner_samples"])
    for m, entry in entries.items():
        config = entry["config"]
        assert config["update"]["name"] == learner["name"]
        assert config["controller"]["noise_std"] == train["expert"]["controller"]["noise_std"]
        assert config["controller"]["horizon"] == preset["controller"]["horizon"]
        data = ckpt.load(folder / config["update"]["checkpoint"], "update")
        assert (data["learner_samples"], data["expert_samples"]) == (m, train["expert_samples"])
        spec = NetSpec(**data["meta"])
        assert (spec.hidden, spec.correction, spec.prior) == (1024, "orthogonal", "mppi")
        # The M samples plus the shifted mean and the previous best, as the controller runs.
        assert (spec.horizon, spec.action_dim, spec.num_samples) == (30, 7, m + 2)
        net = UpdateNet(spec)
        net.load_state_dict(data["model"])  # strict: every tensor of the network, no other
    card = (folder / "README.md").read_text()
    for word in ("franka_obstacles-v1", "l2o --threads 1 train franka_obstacles_l2o"):
        assert word in card, word
    fingerprint = pretrained.fingerprint("franka_obstacles_l2o")
    for split in EVALS:
        committed = json.loads((OBSTACLES / split / "l2o" / "eval.json").read_text())
        assert committed["pretrained"] == fingerprint, split
