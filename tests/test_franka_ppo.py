"""PPO on Franka Reacher at toy scale: the episode context (goal) reaches the collected data,
and each iteration's success is judged against its own episodes' goals."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("warp")
pytest.importorskip("mujoco")

from l2o.api import experiment_config  # noqa: E402
from l2o.envs.update_env import UpdateEnv, spec_from_experiment  # noqa: E402
from l2o.trainers.ppo import PPOTrainer  # noqa: E402

TINY = [
    "task.episode_length=5",
    "controller.horizon=6",
    "train.init_checkpoint=null",
    "train.learner_samples=4",
    "train.iterations=2",
    "train.episodes=2",
    "train.minibatch=5",
    "train.learner={name: learned, hidden: 16}",
    "train.critic_hidden=16",
    "train.critic_warmup=1",
    "train.select_every=0",  # only the training iterations call task.success here
]


def test_update_env_carries_the_goal():
    config = experiment_config("franka_reacher_ppo", TINY)
    env = UpdateEnv(spec_from_experiment(config, 8, observed_samples=4, seed=31), 2)
    td = env.reset()
    assert td.get("state").shape == (2, env.state_dim)
    torch.testing.assert_close(td.get("goal"), env.task.goals(31, 2))
    second = env.reset()  # the next reset batch: episodes 2 and 3
    torch.testing.assert_close(second.get("goal"), env.task.goals(31, 4)[2:])


def test_franka_ppo_success_uses_each_iterations_goals(tmp_path):
    config = experiment_config("franka_reacher_ppo", TINY)
    spec = {k: v for k, v in config.train.items() if k != "name"}
    trainer = PPOTrainer(PPOTrainer.make_config(spec), config, tmp_path)
    seen = []
    original = trainer.task.success

    def spy(episode):
        seen.append(episode.get("record").get("goal")[:, 0].clone())
        return original(episode)

    trainer.task.success = spy
    assert trainer.fit().is_file()
    seed = trainer.task.seeds.train + trainer.config.episode_seed_offset
    goals = trainer.task.goals(seed, 4)
    assert len(seen) == 2
    torch.testing.assert_close(seen[0], goals[:2])
    torch.testing.assert_close(seen[1], goals[2:])  # not episodes 0-1 again
