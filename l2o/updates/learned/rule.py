"""The learned update rules: the TensorDict boundary around a head, and their checkpoints.

A rule class names its head (``Head``) and its registered name (``plugin``); the head's
spec is derived from the rule's config (:func:`net_spec`). A new learned rule is one head
class and one rule class naming it, registered as an ``l2o.updates`` entry point.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import torch

from l2o import checkpoint as ckpt
from l2o.config import ConfigError
from l2o.updates.base import UpdateRule
from l2o.updates.learned.choice import ChoiceHead
from l2o.updates.learned.heads import GatedHead, PlainHead, WeightsHead
from l2o.updates.learned.net import Correction, CostNorm, NetSpec, UpdateNet
from l2o.updates.learned.residual import ResidualHead

logger = logging.getLogger(__name__)

#: The ``format`` field of the checkpoints the rules write.
CHECKPOINT_FORMAT = ckpt.FORMAT
#: Config key named in checkpoint errors.
CHECKPOINT_KEY = "update.checkpoint"
#: At most this many candidates beyond the M samples (the controller's mean and best).
MAX_EXTRAS = 2


# -- checkpoints ------------------------------------------------------------------------
def checkpoint_payload(net: UpdateNet, plugin: str, extra: dict | None = None) -> dict:
    """The loadable part of a checkpoint: header, ``plugin``, ``meta``, ``model``."""
    return {
        **ckpt.header("update"),
        "plugin": plugin,
        "meta": asdict(net.spec),
        "model": {k: v.detach().clone() for k, v in net.state_dict().items()},
        **(extra or {}),
    }


#: Atomic torch.save (kept here for the trainers that import it from this module).
atomic_save = ckpt.atomic_save


def save_checkpoint(net: UpdateNet, path: str | Path, plugin: str = "learned", **extra) -> Path:
    """Write a model-only checkpoint that ``update: {name: ..., checkpoint: path}`` loads."""
    return atomic_save(checkpoint_payload(net, plugin, extra), path)


def load_checkpoint(path: str | Path, key: str = CHECKPOINT_KEY) -> dict:
    """Read a learned-update checkpoint (any version) without running code."""
    return ckpt.load(path, "update", key)


def net_from_checkpoint(data: dict) -> UpdateNet:
    """The network of a loaded checkpoint, weights and statistics restored."""
    net = UpdateNet(NetSpec(**data["meta"]))
    net.load_state_dict(data["model"])
    return net


def resolve_checkpoint(
    template: str, num_candidates: int, key: str = CHECKPOINT_KEY
) -> tuple[Path, dict]:
    """The checkpoint a path names, and its contents; ``{num_samples}`` in the path is
    the learner's sample count M (run folders are ``M{m}``).

    A rule is built for N' = M + X candidates (X <= 2: the controller's appended mean and
    previous best) and does not know X, so it tries M = N', N' - 1, N' - 2 and keeps the
    file trained for N' candidates (and, where recorded, for ``learner_samples`` = M): in
    a run folder one trainer wrote, with one controller, exactly one matches.
    """
    if not ckpt.has_samples_token(template):
        path = Path(template)
        return path, load_checkpoint(path, key)
    tried, found, other = [], [], None
    for extras in range(MAX_EXTRAS + 1):
        m = num_candidates - extras
        if m < 1:
            break
        path = ckpt.expand_samples(template, m)
        tried.append(str(path))
        if not path.is_file():
            continue
        data = load_checkpoint(path, key)
        if data["meta"]["num_samples"] == num_candidates and data.get("learner_samples", m) == m:
            found.append((path, data))
        elif other is None:
            other = (path, data)
    if len(found) > 1:
        raise ConfigError(
            f"{key}: {template} matches {found[0][0]} and {found[1][0]} for "
            f"{num_candidates} candidates; name the file without {ckpt.SAMPLES_TOKEN}"
        )
    if found:
        return found[0]
    if other is not None:  # the dimension check says what is wrong with it
        return other
    raise ConfigError(f"{key}: file not found: {' or '.join(tried)}")


# -- the update rules -------------------------------------------------------------------
@dataclass
class LearnedConfig:
    """Parameters of :class:`LearnedUpdate` (architecture fields apply only without a
    checkpoint; a checkpoint brings its own)."""

    checkpoint: str | None = None
    """Trained weights and normalisation statistics. ``{num_samples}`` in the path is
    replaced by the learner's sample count M (the ``M{m}`` folder of a training run;
    the rule receives M plus the controller's extra mean/best candidates). None: an
    untrained network (what trainers start from)."""
    hidden: int = 1024
    """Width of m_phi's two hidden layers (paper: 1024 Cartpole, 2048 / 4096 Franka)."""
    dropout: float = 0.1
    """Dropout probability (paper: 0.1)."""
    learn_cov: bool = False
    """Also learn the covariance update (off: the paper keeps the covariance fixed)."""
    cost_norm: CostNorm = "dataset"
    """Cost input: "dataset" standardises raw costs with training-set statistics (the
    paper); "relative" subtracts each step's lowest cost first; "minmax" scales each
    step's costs to [0, 1] and adds the standardised log lowest cost."""
    sequence_inputs: int | None = None
    """Also read the control sequences of the last K candidates (1 with the controller's
    ``include_best``: the previous best is not a function of the mean, so without it the
    network cannot tell where that candidate lies); a candidate whose cost is not finite
    is read as zeros. None: trainers choose from the controller (1 with
    ``include_best``, else 0); 0 outside a trainer."""
    temperature: float | None = None
    """Softmax temperature of the weights input and of the MPPI step that
    ``learned_residual`` corrects; for ``learned_choice``, 1 / the initial weight of the
    [0, 1]-scaled costs in the candidate scores (``learned_weights``,
    ``learned_residual`` and ``learned_choice`` only). None: the expert's -- a trainer
    gives its learner the temperature of the expert's update rule
    (:func:`l2o.trainers.learner.learner_config`); 1 outside a trainer."""

    modes: int = 1
    """``learned_residual`` only: K > 1 proposals of the correction, each with a learned
    score; the rule acts on the best-scored one, trained winner-takes-all (so it commits
    to one of several choices the costs cannot tell apart instead of averaging them)."""

    step_scale: float = 1.0
    """At inference: act on the shifted mean plus this multiple of the learned step
    (new mean - shifted mean); 1: the trained rule. A squared-error fit of an expert that
    the inputs predict only in part shrinks its step toward zero; this dial lengthens it
    again. Not stored in checkpoints."""

    matmul_dtype: Literal["float32", "bfloat16"] = "float32"
    """At inference (no gradient taken): the dtype of the network's layers, through
    ``torch.autocast``. "bfloat16" runs them several times faster on CPUs with AMX or
    AVX-512 BF16 and on recent GPUs, and changes the new mean in its last bits (about
    three significant digits of the layers' outputs); the rule's inputs and outputs stay
    in their dtype. Training always computes in float32. Not stored in checkpoints."""

    correction: Correction = "free"
    """``learned_residual`` only: "free" lets the learned correction be any vector;
    "orthogonal" removes its component along MPPI's own step (in the loss's
    standardised units), so the rule always takes all of MPPI's step and the fit cannot
    shrink it. An architecture field: a checkpoint brings its own."""

    loss_decay: float = 1.0
    """Training loss only: weight ``loss_decay ** t`` on horizon step t of the mean's
    squared error (normalised to mean 1; 1: every step alike, the paper's loss). Below 1
    the fit spends its capacity on the first actions, the executed one first. An
    architecture field: a checkpoint brings its own."""

    def __post_init__(self):
        if not 0.0 < self.loss_decay <= 1.0:
            raise ConfigError(f"loss_decay must be in (0, 1], got {self.loss_decay}")
        if self.step_scale <= 0:
            raise ConfigError(f"step_scale must be > 0, got {self.step_scale}")
        if self.modes < 1:
            raise ConfigError(f"modes must be >= 1, got {self.modes}")
        if self.hidden < 1:
            raise ConfigError(f"hidden must be >= 1, got {self.hidden}")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"dropout must be in [0, 1), got {self.dropout}")
        if self.temperature is not None and self.temperature <= 0:
            raise ConfigError(f"temperature must be > 0, got {self.temperature}")
        if self.sequence_inputs is not None and self.sequence_inputs < 0:
            raise ConfigError(f"sequence_inputs must be >= 0, got {self.sequence_inputs}")


def net_spec(
    head: type[UpdateNet], config: Any, num_samples: int, horizon: int, action_dim: int
) -> NetSpec:
    """The spec of ``head``'s network for a rule config: every :class:`NetSpec` field the
    config has, the fields the head fixes (``head.spec_fields``), and the dimensions."""
    names = {f.name for f in dataclasses.fields(NetSpec)}
    values = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    values = {k: v for k, v in values.items() if k in names}
    values["sequence_inputs"] = values.get("sequence_inputs") or 0
    if values.get("temperature", 0.0) is None:  # no expert to take it from
        values["temperature"] = 1.0
    values.update(head.spec_fields, head=head.head_name)
    return NetSpec(horizon=horizon, action_dim=action_dim, num_samples=num_samples, **values)


class LearnedUpdate(UpdateRule):
    """Gated learned update, eq. ``learned_update_final``; trained for one sample count.

    Args:
        config: :class:`LearnedConfig`.
        num_samples, horizon, action_dim: the controller's (M candidates, H, A); with a
            checkpoint they must equal the ones it was trained for (ConfigError otherwise).
    """

    Config = LearnedConfig
    any_num_samples: ClassVar[bool] = False
    #: Registered name, stored in checkpoints so a file is loaded by the matching plugin.
    plugin: ClassVar[str] = "learned"
    #: The network this rule acts with.
    Head: ClassVar[type[UpdateNet]] = GatedHead

    def __init__(self, config: LearnedConfig, num_samples: int, horizon: int, action_dim: int):
        super().__init__(config, num_samples, horizon, action_dim)
        self.Head.check_config(config, self.plugin)
        if config.checkpoint is None:
            self.net = self.Head(net_spec(self.Head, config, num_samples, horizon, action_dim))
            self.checkpoint_path: Path | None = None
        else:
            path, data = resolve_checkpoint(config.checkpoint, num_samples)
            self._check_dimensions(data, path, num_samples, horizon, action_dim)
            self.net = net_from_checkpoint(data)
            self.checkpoint_path = path
            logger.debug("loaded %s from %s", self.plugin, path)
        # Inference by default: dropout off. Trainers switch to train() while fitting.
        self.net.eval()

    def _check_dimensions(self, data: dict, path: Path, n: int, h: int, a: int) -> None:
        meta = data["meta"]
        if data.get("plugin") != self.plugin:
            raise ConfigError(
                f"update.checkpoint: {path} holds a {data.get('plugin')!r} network; "
                f"load it with update.name={data.get('plugin')}, not {self.plugin}"
            )
        for what, mine, theirs in (
            ("num_samples (N)", n, meta["num_samples"]),
            ("horizon (H)", h, meta["horizon"]),
            ("action_dim (A)", a, meta["action_dim"]),
        ):
            if mine != theirs:
                raise ConfigError(
                    f"update.checkpoint: {path} was trained for {what} = {theirs}, but the "
                    f"controller has {what} = {mine}"
                )

    def check_num_samples(self, num_samples: int) -> None:
        # The base message would not say which checkpoint; name it so the fix is obvious.
        if num_samples != self.num_samples:
            where = f" ({self.checkpoint_path})" if self.checkpoint_path else ""
            raise ValueError(
                f"{type(self).__name__}{where} was trained for num_samples (N) = "
                f"{self.num_samples}, the controller gives {num_samples}"
            )

    def _update(self, mean, cov, costs, samples, state):
        k = self.net.spec.sequence_inputs
        dtype = self.net.mean_loc.dtype
        if mean.dtype != dtype:  # e.g. a float64 controller around a float32 network
            mean_in, cov_in, costs = mean.to(dtype), cov.to(dtype), costs.to(dtype)
            # Only what the network reads: all candidates for its prior, else the last k.
            samples = (
                samples.to(dtype)
                if self.net.uses_candidates
                else samples[:, samples.shape[1] - k :].to(dtype)
            )
        else:
            mean_in, cov_in = mean, cov
        if self.config.matmul_dtype == "bfloat16" and not torch.is_grad_enabled():
            bf16 = torch.bfloat16
            with torch.autocast(mean_in.device.type, dtype=bf16), self.net.layers_in(bf16):
                new_mean, new_cov = self.net.from_candidates(mean_in, cov_in, costs, samples)
            new_mean, new_cov = new_mean.to(mean_in.dtype), new_cov.to(mean_in.dtype)
        else:
            new_mean, new_cov = self.net.from_candidates(mean_in, cov_in, costs, samples)
        scale = self.config.step_scale
        if scale != 1.0:
            new_mean = mean_in + scale * (new_mean - mean_in)
        # A fixed covariance passes through untouched (no float32 round trip).
        new_cov = new_cov.to(cov.dtype) if self.net.spec.learn_cov else cov
        return new_mean.to(mean.dtype), new_cov, state

    def save(self, path: str | Path, **extra) -> Path:
        """Write this rule's network as a loadable checkpoint."""
        return save_checkpoint(self.net, path, self.plugin, **extra)


class PlainLearnedUpdate(LearnedUpdate):
    """Ablation: an ungated MLP, mu = h_mu (the paper found the gated form much better)."""

    plugin: ClassVar[str] = "learned_plain"
    Head: ClassVar[type[UpdateNet]] = PlainHead


class WeightsLearnedUpdate(LearnedUpdate):
    """Ablation: the gated network fed softmax sample weights instead of costs."""

    plugin: ClassVar[str] = "learned_weights"
    Head: ClassVar[type[UpdateNet]] = WeightsHead


class ResidualLearnedUpdate(LearnedUpdate):
    """Beyond the paper: MPPI's step at ``temperature`` plus a learned correction that
    starts at zero (the network reads the softmax weights, as ``learned_weights``)."""

    plugin: ClassVar[str] = "learned_residual"
    Head: ClassVar[type[UpdateNet]] = ResidualHead


class ChoiceLearnedUpdate(LearnedUpdate):
    """Beyond the paper: the new mean is one of the M candidates, picked by learned scores
    that start as "lowest cost" (the network reads the costs; ``cost_norm: minmax`` gives
    it each step's scaled costs and their level)."""

    plugin: ClassVar[str] = "learned_choice"
    Head: ClassVar[type[UpdateNet]] = ChoiceHead


#: Registered name -> rule class, for trainers building a learner from a spec name.
RULES = {
    cls.plugin: cls
    for cls in (
        LearnedUpdate,
        PlainLearnedUpdate,
        WeightsLearnedUpdate,
        ResidualLearnedUpdate,
        ChoiceLearnedUpdate,
    )
}
