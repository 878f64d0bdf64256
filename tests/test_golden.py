"""Golden tests: the current closed-loop behaviour, pinned bit for bit.

What is pinned (values in ``tests/golden/*.json``):

* ``cartpole_mppi.json``: tuned MPPI (built-in config ``cartpole``, task ``cartpole-v1`` with
  the per-N parameters of ``l2o/configs/tuned/cartpole.yaml``) on the first 8 test episodes
  at N = 8, 4, 2: ``l2o eval``'s per-episode success flags, and from the Python API the
  per-episode costs and the first 5 actions of every episode.
* ``franka_reacher_mppi.json``: tuned MPPI (``franka_reacher``, ``franka_reacher-v2``) on
  the first 3 test episodes at N = 16 and 4: ``l2o eval``'s success flags and per-episode
  metrics (path length, final distance, jerk), and the first 5 actions of every episode.
* ``cartpole_dagger.json``: a tiny seeded DAgger run of ``cartpole_l2o`` (32-sample expert,
  8 bootstrap episodes, one DAgger iteration of 4 rollouts, a 32-wide network, M = 4)
  trained here with ``l2o train``: its ``history.json`` losses, then ``l2o eval``'s
  success flags on 4 test episodes and, from the Python API, their costs and first actions.

Why: these runs exercise the whole stack (configs and tuned files, samplers, update rules,
the Warp rollouts, the plant, the DAgger data collection, training and checkpoints), so a
refactor that is meant to change nothing must leave every figure here identical on the same
machine. Floats are compared exactly: JSON stores each float32 value as its float64
``repr``, which round-trips without loss.

The MPPI figures use no matrix products: they are the same on every x86-64 CPU tested
(Intel Xeon and AMD EPYC) and have one file each. The DAgger run's go through torch's BLAS
(MKL), whose kernels, and so whose last bits, depend on the CPU vendor and instruction set
(``l2o.eval.provenance.numerics_key``): it has one file per key,
``cartpole_dagger-<key>.json``, and on a machine whose key has no file the test skips and
says how to record one (from an unchanged checkout, then compare the refactor against it).
Each file names the machine it was recorded on (``recorded_on``) and its key.

Regenerate: ``L2O_REGENERATE_GOLDEN=1 python -m pytest tests/test_golden.py`` writes the
files (the DAgger run's for this machine's key) instead of comparing, and every test then fails saying so, so that a regeneration
never passes silently. A change of these figures is a change of behaviour: make it only on
purpose, and document it (what changed, why, and the new figures) in the commit message.

Interfaces used (keep them working, or update this file with the refactor): the CLI
``python -m l2o --threads 1 eval CONFIG --samples ... --episodes ... --out DIR
--no-progress [--methods M] [key=value]`` and its ``eval.json`` (``rows[*].method,
num_samples, success_per_episode, metrics_per_episode``); ``python -m l2o --threads 1 train
CONFIG --run-dir DIR key=value...`` and its ``learned.yaml`` and ``M<m>/history.json``; and
the Python API ``l2o.api.load_config``, ``merge``, ``experiment_config``, ``make_task``,
``build_controller``, ``task.seeds.test``, ``task.make_env(B, seed, device)``,
``env.reset()/step()``, ``controller.reset(td)`` and ``controller(td)``.
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml
from tensordict import TensorDict

from l2o.api import build_controller, experiment_config, load_config, make_task, merge
from l2o.eval.provenance import numerics_key

pytestmark = pytest.mark.slow

GOLDEN_DIR = Path(__file__).parent / "golden"
REGENERATE = os.environ.get("L2O_REGENERATE_GOLDEN", "") == "1"
CONFIG_DIR = Path(__file__).parents[1] / "l2o" / "configs"
#: Actions pinned per episode (from the start).
FIRST_STEPS = 5


@pytest.fixture(autouse=True)
def one_thread():
    """The in-process rollouts run on one torch thread, like the CLI's ``--threads 1``
    (a thread pool may split reductions differently, changing the last bits)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def machine() -> str:
    """The machine the figures depend on: CPU model, architecture, torch build."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model} ({platform.machine()}), torch {torch.__version__}, {platform.system()}"


def l2o(*args: str, cwd: Path) -> None:
    """Run ``python -m l2o --threads 1 ARGS`` in ``cwd``; fail with its output if it fails."""
    command = [sys.executable, "-m", "l2o", "--threads", "1", *args]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    proc = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.fail(f"{' '.join(command)} exited {proc.returncode}:\n{proc.stdout}{proc.stderr}")


def shown(args: list[str], tmp_path: Path) -> str:
    """The command line of ``l2o(*args)`` as the golden file records it (not compared)."""
    return "l2o --threads 1 " + " ".join(args).replace(str(tmp_path), "TMP")


def eval_rows(out: Path) -> dict[int, dict]:
    """``eval.json``'s rows by sample count (one method per eval here)."""
    rows = json.loads((out / "eval.json").read_text())["rows"]
    return {row["num_samples"]: row for row in rows}


def tuned_config(source: str, tuned: Path, num_samples: int):
    """The config ``l2o eval`` runs for ``source`` at ``num_samples``: the per-N overrides
    of the ``tuned`` file (``l2o tune``'s / ``learned.yaml``'s format) merged on top, with
    a relative checkpoint path taken relative to that file."""
    overrides = yaml.safe_load(tuned.read_text())["samples"][num_samples]["config"]
    for section in ("update", "sampler"):
        path = overrides.get(section, {}).get("checkpoint")
        if isinstance(path, str) and not Path(path).is_absolute():
            overrides[section]["checkpoint"] = str(tuned.parent / path)
    raw = merge(load_config(source), overrides)
    return experiment_config(merge(raw, {"controller": {"num_samples": num_samples}}))


@torch.no_grad()
def rollout(config, episodes: int, steps: int | None = None) -> dict[str, torch.Tensor]:
    """Episodes 0..B-1 of the task's test seed in one batch of environments, for ``steps``
    control steps (default: the whole episode).

    Returns ``action`` (B, steps, A), ``state`` (B, steps + 1, S) with the initial state
    first, and ``episode_cost`` (B,) minus the summed plant reward.
    """
    task = make_task(config)
    controller = build_controller(config, task=task)
    env = task.make_env(episodes, task.seeds.test, config.device)
    td = env.reset()
    controller.reset(td)
    states, actions, rewards = [td.get(task.state_key)], [], []
    for _ in range(task.episode_length if steps is None else steps):
        td = controller(td)
        actions.append(td.get("action"))
        mpc = td.get("mpc")  # the controller's warm start rides along the plant's step
        td = env.step(td.select("action", *td.keys() - {"next", "mpc"})).get("next")
        td.set("mpc", mpc)
        rewards.append(td.get("reward")[..., 0])
        states.append(td.get(task.state_key))
    return {
        "action": torch.stack(actions, 1),
        "state": torch.stack(states, 1),
        "episode_cost": -torch.stack(rewards, 1).sum(1),
        "task": task,
    }


def floats(t: torch.Tensor) -> list:
    """Nested lists of the exact float64 values of a (float32) tensor."""
    return t.detach().cpu().double().tolist()


def differences(expected, actual, path: str = "") -> list[str]:
    """Every place where ``actual`` differs from ``expected`` (exact comparison)."""
    if isinstance(expected, dict) and isinstance(actual, dict):
        out = [f"{path}.{k}: missing" for k in expected if k not in actual]
        out += [f"{path}.{k}: unexpected" for k in actual if k not in expected]
        for k in expected:
            if k in actual:
                out += differences(expected[k], actual[k], f"{path}.{k}")
        return out
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            return [f"{path}: length {len(actual)}, golden {len(expected)}"]
        return [
            d
            for i, (e, a) in enumerate(zip(expected, actual))
            for d in differences(e, a, f"{path}[{i}]")
        ]
    if type(expected) is not type(actual) or expected != actual:
        return [f"{path}: {actual!r}, golden {expected!r}"]
    return []


def key_slug(key: str) -> str:
    """A numerics key as part of a file name: ``GenuineIntel-AVX512-torch-2.13.0-cpu``."""
    return re.sub(r"[^A-Za-z0-9.]+", "-", key).strip("-")


def check_golden(name: str, pinned: dict, commands: list[str], per_numerics: bool = False):
    """Compare ``pinned`` with ``tests/golden/<name>.json`` exactly (or write it when
    regenerating, and fail so that a regeneration never passes). With ``per_numerics``
    the file is ``<name>-<this machine's numerics key>.json``, and the test skips where
    none is recorded for the key."""
    key = numerics_key()
    path = GOLDEN_DIR / (f"{name}-{key_slug(key)}.json" if per_numerics else f"{name}.json")
    # Through JSON both ways, so ints, floats and bools compare as they are stored.
    pinned = json.loads(json.dumps(pinned))
    if REGENERATE:
        GOLDEN_DIR.mkdir(exist_ok=True)
        record = {"recorded_on": machine(), "numerics": key, "commands": commands}
        path.write_text(json.dumps({**record, "pinned": pinned}, indent=1) + "\n")
        pytest.fail(f"L2O_REGENERATE_GOLDEN=1: regenerated {path}; rerun without it to compare")
    if per_numerics and not path.is_file():
        recorded = sorted(p.name for p in GOLDEN_DIR.glob(f"{name}-*.json"))
        pytest.skip(
            f"no {name} golden for this machine's numerics ({key}; recorded: "
            f"{', '.join(recorded) or 'none'}): record one from an unchanged checkout with "
            "L2O_REGENERATE_GOLDEN=1"
        )
    if not path.is_file():
        pytest.fail(f"{path} is missing; write it with L2O_REGENERATE_GOLDEN=1")
    golden = json.loads(path.read_text())
    if per_numerics:
        assert golden["numerics"] == key, f"{path.name} was recorded for {golden['numerics']}"
    found = differences(golden["pinned"], pinned)
    if found:
        shown = "\n  ".join(found[:20]) + (
            f"\n  ... {len(found) - 20} more" if len(found) > 20 else ""
        )
        pytest.fail(
            f"{name}: {len(found)} value(s) differ from {path.name} (recorded on "
            f"{golden['recorded_on']}; this machine: {machine()}):\n  {shown}"
        )


def test_cartpole_tuned_mppi(tmp_path):
    samples, episodes = [8, 4, 2], 8
    args = ["eval", "cartpole", "--samples", ",".join(map(str, samples))]
    args += ["--episodes", str(episodes), "--out", str(tmp_path / "eval"), "--no-progress"]
    l2o(*args, cwd=tmp_path)
    rows = eval_rows(tmp_path / "eval")
    pinned = {}
    for n in samples:
        run = rollout(tuned_config("cartpole", CONFIG_DIR / "tuned" / "cartpole.yaml", n), episodes)
        success = run["task"].success(TensorDict({"state": run["state"]}, batch_size=[episodes]))
        # The Python API runs what `l2o eval` runs (same tuned parameters, same episodes).
        assert success.tolist() == rows[n]["success_per_episode"], f"N={n}"
        pinned[str(n)] = {
            "success_per_episode": rows[n]["success_per_episode"],
            "episode_cost": floats(run["episode_cost"]),
            "first_actions": floats(run["action"][:, :FIRST_STEPS]),
        }
    check_golden("cartpole_mppi", pinned, [shown(args, tmp_path)])


def test_franka_reacher_tuned_mppi(tmp_path):
    pytest.importorskip("pytorch_kinematics")
    samples, episodes = [16, 4], 3
    args = ["eval", "franka_reacher", "--samples", ",".join(map(str, samples))]
    args += ["--episodes", str(episodes), "--out", str(tmp_path / "eval"), "--no-progress"]
    l2o(*args, cwd=tmp_path)
    rows = eval_rows(tmp_path / "eval")
    pinned = {}
    for n in samples:
        config = tuned_config("franka_reacher", CONFIG_DIR / "tuned" / "franka_reacher.yaml", n)
        run = rollout(config, episodes, FIRST_STEPS)
        pinned[str(n)] = {
            "success_per_episode": rows[n]["success_per_episode"],
            "metrics_per_episode": rows[n]["metrics_per_episode"],
            "first_actions": floats(run["action"]),
        }
    check_golden("franka_reacher_mppi", pinned, [shown(args, tmp_path)])


#: The tiny DAgger run: every knob that sets its size (cartpole_l2o.yaml's values are the
#: compute-matched full run).
DAGGER_OVERRIDES = [
    "train.learner_samples=[4]",
    "train.expert_samples=32",
    "train.bootstrap_episodes=8",
    "train.val_fraction=0.25",
    "train.rollout_batch=8",
    "train.iterations=1",
    "train.rollouts=4",
    "train.epochs=2",
    "train.max_steps=20",
    "train.batch_size=64",
    "train.learner.hidden=32",
    "train.seed=0",
    "train.progress=false",
]
#: history.json entries pinned per iteration (not the wall-clock ones).
HISTORY_KEYS = (
    "iteration",
    "epoch",
    "train_loss",
    "val_loss",
    "start_val",
    "best_val",
    "steps",
    "beta",
    "expert_share",
    "rollout_success",
    "rows",
    "new_rows",
    "val_gain",
    "val_gain_mppi",
)


def test_cartpole_tiny_dagger(tmp_path):
    m, episodes = 4, 4
    run_dir = tmp_path / "train"
    train = ["train", "cartpole_l2o", "--run-dir", str(run_dir), *DAGGER_OVERRIDES]
    l2o(*train, cwd=tmp_path)
    history = json.loads((run_dir / f"M{m}" / "history.json").read_text())
    learned = run_dir / "learned.yaml"
    evaluate = ["eval", "cartpole_l2o", "--methods", "l2o", "--samples", str(m)]
    evaluate += ["--episodes", str(episodes), "--out", str(tmp_path / "eval"), "--no-progress"]
    evaluate += [f"eval.methods.l2o.tuned={learned}"]
    l2o(*evaluate, cwd=tmp_path)
    row = eval_rows(tmp_path / "eval")[m]
    assert row["method"] == "l2o"
    run = rollout(tuned_config("cartpole_l2o", learned, m), episodes)
    success = run["task"].success(TensorDict({"state": run["state"]}, batch_size=[episodes]))
    assert success.tolist() == row["success_per_episode"]
    pinned = {
        "history": [{k: record[k] for k in HISTORY_KEYS} for record in history],
        "success_per_episode": row["success_per_episode"],
        "episode_cost": floats(run["episode_cost"]),
        "first_actions": floats(run["action"][:, :FIRST_STEPS]),
    }
    commands = [shown(train, tmp_path), shown(evaluate, tmp_path)]
    check_golden("cartpole_dagger", pinned, commands, per_numerics=True)
