"""DAgger end to end on Franka Reacher at toy scale: the goal reaches expert and learner,
the rollout success is judged against each episode's own goal, and the learner evaluates."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("warp")
pytest.importorskip("mujoco")

from l2o.api import build_controller, experiment_config, make_task  # noqa: E402
from l2o.eval.evaluate import method_config  # noqa: E402
from l2o.eval.rollout import run_episodes  # noqa: E402
from l2o.trainers.dagger import DAggerTrainer  # noqa: E402

TINY = [
    "task.episode_length=6",
    "controller.horizon=8",
    "train.learner_samples=[4]",
    "train.expert_samples=8",
    "train.bootstrap_episodes=4",
    "train.rollout_batch=2",  # two bootstrap chunks: the second has its own goals
    "train.iterations=1",
    "train.rollouts=2",
    "train.max_steps=3",
    "train.batch_size=16",
    "train.learner.hidden=32",
    "train.progress=false",
]


def test_franka_dagger_smoke(tmp_path):
    config = experiment_config("franka_reacher_l2o", TINY)
    spec = {k: v for k, v in config.train.items() if k != "name"}
    trainer = DAggerTrainer(DAggerTrainer.make_config(spec, prefix="train"), config, tmp_path)
    assert trainer.n == 8 and trainer.expert.update_rule.config.temperature == 0.01

    # The rollout record carries the goals, so success is judged against the right ones
    # even for a later chunk (whose goals differ from episodes 0..B-1 of the seed).
    seen = []
    original = trainer.task.success

    def spy(episode):
        seen.append(episode.get("record").get("goal")[:, 0].clone())
        return original(episode)

    trainer.task.success = spy
    rows = trainer.collect(2, trainer.task.seeds.train, 2, 1.0, None, None, torch.Generator())
    assert rows.batch_size[0] == 2 * 6
    assert not torch.allclose(seen[-1], trainer.task.goals(trainer.task.seeds.train, 2))
    trainer.task.success = original

    final = trainer.fit()
    assert final.is_file() and (tmp_path / "learned.yaml").is_file()
    raw = method_config(config, {"tuned": str(tmp_path / "learned.yaml")}, 4, None)
    cfg = experiment_config(raw)
    assert cfg.update["name"] == "learned"
    task = make_task(cfg)
    episode, _ = run_episodes(build_controller(cfg, task=task), task, 2, task.seeds.test)
    assert torch.isfinite(episode.get("action")).all()
    assert task.success(episode).shape == (2,)
