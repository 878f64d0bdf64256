"""The part every learned update shares: its spec, input features, normaliser and MLP.

:class:`UpdateNet` is the trunk m_phi (a 2-hidden-layer ReLU MLP with dropout over the
whole horizon) and the base class of the heads. A head is a subclass that says how wide
the MLP's output is and what it means; it owns its forward, its loss and its prior. The
interface the trainers call (all shapes: B batch, H horizon, A action dim, M candidates):

* ``forward(mean, cov, costs, sequences=None, prior=None) -> (new_mean, new_cov)``;
* ``from_candidates(mean, cov, costs, candidates)``: forward from all M candidates
  (B, M, H, A), with the sequences and prior derived from them (how the rule acts);
* ``prior_input(costs, candidates)``: forward's ``prior`` from the M candidates;
* ``training_prior(costs, candidates, target_mean)``: ``row_loss``'s ``prior``;
* ``row_loss(mean, cov, costs, sequences, prior, target_mean, target_cov) -> (B,)``;
* ``fit_normalizer(mean, cov, costs)``, ``inputs(...)``, ``input_dim``, ``mean_scale``;
* ``uses_candidates``: whether forward needs the candidates (prior not None); a trainer
  that does not see them (PPO) refuses such a head.

A head class registers itself under ``head_name`` when it is defined;
``UpdateNet(spec)`` builds the head that ``spec.head`` names (checkpoints written before
heads had names are mapped from their ``prior`` / ``gated`` / ``cost_input`` fields).
"""

from __future__ import annotations

import copy
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import torch
from torch import nn

from l2o.config import ConfigError
from l2o.updates.mppi import softmax_weights

#: Standardised network inputs are clipped to this range; a +inf cost maps to the top.
INPUT_CLIP = 10.0

CostInput = Literal["costs", "weights"]
CostNorm = Literal["dataset", "relative", "minmax"]
Prior = Literal["none", "mppi", "choice"]
Correction = Literal["free", "orthogonal"]

#: Registered head name -> head class (filled by :meth:`UpdateNet.__init_subclass__`).
HEADS: dict[str, type[UpdateNet]] = {}


@dataclass
class NetSpec:
    """Everything needed to rebuild an :class:`UpdateNet` (stored in checkpoints)."""

    horizon: int
    """H."""
    action_dim: int
    """A."""
    num_samples: int
    """M, the number of sample costs the network reads."""
    hidden: int = 1024
    """Width of both hidden layers."""
    dropout: float = 0.1
    """Dropout probability after each hidden layer."""
    learn_cov: bool = False
    """Also predict the covariance (gated like the mean)."""
    gated: bool = True
    """Gated (GRU-like) update; False gives the plain-MLP ablation."""
    cost_input: CostInput = "costs"
    """"costs": per-sample total costs; "weights": their softmax weights (ablation)."""
    cost_norm: CostNorm = "dataset"
    """"dataset": standardise raw costs with training-set statistics (the paper);
    "relative": subtract each step's lowest cost first, then standardise; "minmax": each
    step's costs scaled to [0, 1] (as the MPPI expert does) plus one input, the step's
    standardised log lowest cost, that keeps the absolute level."""
    sequence_inputs: int = 0
    """K: also read the control sequences of the last K candidates (zeroed for one whose
    cost is not finite). The samples are a function of (mean, cov), but an appended
    previous-best candidate is not."""
    temperature: float = 1.0
    """Softmax temperature of the "weights" input (and of the "mppi" prior)."""
    prior: Prior = "none"
    """"none": the gated or plain proposal h_mu; "mppi": mu = MPPI's weighted mean of all
    M candidates at ``temperature`` plus the network's correction (ungated; zero at
    initialisation). "choice": mu = the candidate U_j, j = argmax_i l_i, l_i = -s * c_i +
    delta_i (the MLP outputs the M scores delta)."""
    modes: int = 1
    """K proposals of the "mppi" prior's correction, each with a score; the rule acts on
    the best-scored one and is trained winner-takes-all (K = 1: one correction, squared
    error)."""
    correction: Correction = "free"
    """The "mppi" prior's correction: "free" (any vector), or "orthogonal": its component
    along MPPI's own step (prior - shifted mean, in the standardised units of the loss)
    is removed row by row, so the rule takes all of MPPI's step and adds only a sideways
    part (see :func:`~l2o.updates.learned.residual.orthogonal_part`)."""
    loss_decay: float = 1.0
    """Weight of horizon step t in the mean's squared error: ``loss_decay ** t``,
    normalised to mean 1 over the horizon (1: every step alike, the paper's loss; below
    1: the first actions, the executed one first, count more)."""
    min_cov: float = 1e-6
    """Floor on a learned covariance."""
    head: str = ""
    """The head class's registered name (:data:`HEADS`); "": derived from ``prior``,
    ``gated`` and ``cost_input`` (checkpoints written before heads had names)."""


def head_name(spec: NetSpec) -> str:
    """The head that builds ``spec``'s network."""
    if spec.head:
        return spec.head
    if spec.prior == "choice":
        return "choice"
    if spec.prior == "mppi":
        return "residual"
    if spec.gated:
        return "weights" if spec.cost_input == "weights" else "gated"
    return "plain"


def head_class(spec: NetSpec) -> type[UpdateNet]:
    """The registered head class of ``spec`` (ValueError if none is registered)."""
    name = head_name(spec)
    if name not in HEADS:
        raise ValueError(f"no learned-update head {name!r} is registered (have {sorted(HEADS)})")
    return HEADS[name]


class UpdateNet(nn.Module):
    """m_phi: a 2-hidden-layer ReLU MLP with dropout, over the whole horizon jointly,
    and the base class of the heads (module docstring).

    Normalisation statistics are buffers (``*_loc``/``*_scale``), set from training data
    with :meth:`fit_normalizer`, so a state dict round trip restores them with the weights.

    Shapes: B batch, H horizon, A action dim, M samples, D = H * A.
    """

    #: Registered name of the head ("" for the trunk itself).
    head_name: ClassVar[str] = ""
    #: The :class:`NetSpec` fields this head fixes (a rule's spec takes them from here).
    spec_fields: ClassVar[dict[str, Any]] = {}
    #: Whether :meth:`forward` needs the candidates (its ``prior``).
    uses_candidates: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.head_name:
            HEADS[cls.head_name] = cls

    def __new__(cls, spec: NetSpec | None = None, *args, **kwargs):
        # UpdateNet(spec) builds the spec's head; a copy (spec None) keeps its class.
        if cls is UpdateNet and spec is not None:
            cls = head_class(spec)
        return super().__new__(cls)

    def __init__(self, spec: NetSpec):
        super().__init__()
        self.spec = spec
        d = spec.horizon * spec.action_dim
        #: True when the input carries the "minmax" absolute-level feature.
        self.has_level = spec.cost_norm == "minmax" and spec.cost_input == "costs"
        #: Input width: mean, log-cov, M cost features, (level), K sequences.
        self.input_dim = 2 * d + spec.num_samples + self.has_level + spec.sequence_inputs * d
        self.check_spec(spec)
        self.mlp = nn.Sequential(
            nn.Linear(self.input_dim, spec.hidden),
            nn.ReLU(),
            nn.Dropout(spec.dropout),
            nn.Linear(spec.hidden, spec.hidden),
            nn.ReLU(),
            nn.Dropout(spec.dropout),
            nn.Linear(spec.hidden, self.output_dim()),
        )
        with torch.no_grad():
            self.init_output()
        # Not persistent: a function of the spec, so older checkpoints load unchanged.
        self.register_buffer("loss_weights", self.horizon_weights(spec), persistent=False)
        for name, size in (("mean", d), ("logcov", d), ("cost", 1), ("level", 1)):
            self.register_buffer(f"{name}_loc", torch.zeros(size))
            self.register_buffer(f"{name}_scale", torch.ones(size))

    @contextmanager
    def layers_in(self, dtype: torch.dtype):
        """Within this block the MLP's layers are a copy of them cast to ``dtype`` (at
        inference, under ``torch.autocast`` of that dtype): autocast would cast every
        weight matrix again on every call, which costs more than the product itself at
        the batch sizes of a control step. The copy is made once and again only after
        the weights change (their addresses or version counters), so it is the cast
        autocast makes, and the floats are autocast's."""
        key = (dtype, tuple((p.data_ptr(), p._version) for p in self.mlp.parameters()))
        cached = self.__dict__.get("_cast_mlp")
        if cached is None or cached[0] != key:
            cast = copy.deepcopy(self.mlp).to(dtype)
            cast.requires_grad_(False)
            cached = self.__dict__["_cast_mlp"] = (key, cast)
        original = self._modules["mlp"]
        self._modules["mlp"] = cached[1]
        try:
            yield
        finally:
            self._modules["mlp"] = original

    # -- what a head defines -------------------------------------------------------------
    @classmethod
    def check_config(cls, config: Any, plugin: str) -> None:
        """ConfigError for a rule config (:class:`~l2o.updates.learned.LearnedConfig`)
        that sets options this head has no use for; ``plugin`` names the rule."""
        if config.modes > 1:
            raise ConfigError(
                f"{plugin}: modes = {config.modes} needs learned_residual (K proposals "
                "of its correction); use modes: 1"
            )
        if cls.uses_candidates and config.learn_cov:
            raise ConfigError(
                f"{plugin}: learn_cov must be false (its step, from the candidates, "
                "is mean-only); use learned or learned_plain to learn the covariance"
            )
        if config.correction != "free":
            raise ConfigError(
                f"{plugin}: correction = {config.correction!r} constrains the "
                "correction of MPPI's step; only learned_residual has one (use 'free')"
            )

    def check_spec(self, spec: NetSpec) -> None:
        """ValueError for a spec this head cannot build (before any weight is drawn)."""
        if spec.modes > 1:
            raise ValueError("modes > 1 needs the mppi prior (learned_residual)")

    def output_dim(self) -> int:
        """Width of the MLP's last layer."""
        raise NotImplementedError

    def init_output(self) -> None:
        """Initialise the last layer (under ``no_grad``, right after the MLP's default init)."""
        raise NotImplementedError

    def prior_input(self, costs: torch.Tensor, candidates: torch.Tensor) -> torch.Tensor | None:
        """:meth:`forward`'s ``prior`` from costs (B, M) and candidates (B, M, H, A)."""
        return None

    def training_prior(
        self, costs: torch.Tensor, candidates: torch.Tensor, target_mean: torch.Tensor
    ) -> torch.Tensor | None:
        """:meth:`row_loss`'s ``prior`` per row from costs (B, M), candidates (B, M, H, A)
        and the expert's new mean (B, H, A); a trainer computes it once per dataset."""
        return self.prior_input(costs, candidates)

    def forward(
        self,
        mean: torch.Tensor,
        cov: torch.Tensor,
        costs: torch.Tensor,
        sequences: torch.Tensor | None = None,
        prior: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """New (mean, cov), each (B, H, A), from shifted mean, cov (B, H, A), costs (B, M),
        the last K candidates' sequences (B, K, H, A) when the spec reads them, and the
        head's prior (:meth:`prior_input`) when it has one."""
        raise NotImplementedError

    def row_loss(
        self,
        mean: torch.Tensor,
        cov: torch.Tensor,
        costs: torch.Tensor,
        sequences: torch.Tensor | None,
        prior: torch.Tensor | None,
        target_mean: torch.Tensor,
        target_cov: torch.Tensor,
    ) -> torch.Tensor:
        """The training loss per row (B,), from :meth:`forward`'s inputs (``prior`` as
        :meth:`training_prior` gives it) and the expert's new mean and cov (B, H, A); by
        default :meth:`target_loss` of :meth:`forward`'s output."""
        new_mean, new_cov = self(mean, cov, costs, sequences, prior)
        return self.target_loss(new_mean, new_cov, target_mean, target_cov)

    # -- shared ----------------------------------------------------------------------------
    @staticmethod
    def horizon_weights(spec: NetSpec) -> torch.Tensor:
        """Per-entry weights (H * A,) of the mean's squared error: ``loss_decay ** t`` for
        each of step t's A entries, normalised to mean 1."""
        steps = spec.loss_decay ** torch.arange(spec.horizon, dtype=torch.float64)
        steps = steps / steps.mean()
        return steps.repeat_interleave(spec.action_dim).float()

    def cost_features(self, costs: torch.Tensor) -> torch.Tensor:
        """Raw per-sample features before standardisation: costs (B, M) -> (B, M).

        +inf costs (failed samples) stay +inf for "costs" and get weight 0 for "weights".
        """
        spec = self.spec
        if spec.cost_input == "weights":
            return softmax_weights(costs, spec.temperature)
        if spec.cost_norm == "relative":
            return costs - self._lowest(costs)
        if spec.cost_norm == "minmax":
            return self._minmax(costs)
        return costs

    @classmethod
    def _minmax(cls, costs: torch.Tensor) -> torch.Tensor:
        """Each row's costs scaled to [0, 1] over its finite ones, (B, M); failed: 1."""
        finite = torch.isfinite(costs)
        low = cls._lowest(costs)
        high = torch.where(finite, costs, torch.full_like(costs, -torch.inf)).amax(-1, True)
        high = torch.maximum(high.nan_to_num(0.0, neginf=0.0), low)
        scaled = (costs - low) / (high - low).clamp_min(1e-12)
        return torch.where(finite, scaled, torch.ones_like(scaled))

    @staticmethod
    def _lowest(costs: torch.Tensor) -> torch.Tensor:
        """Each row's lowest finite cost, (B, 1) (0 for a row without one)."""
        finite = torch.isfinite(costs)
        low = torch.where(finite, costs, torch.full_like(costs, torch.inf)).amin(-1, True)
        return low.nan_to_num(0.0, posinf=0.0)

    def _level(self, costs: torch.Tensor) -> torch.Tensor:
        """The "minmax" input's absolute level: log(1 + lowest cost), (B, 1)."""
        return torch.log1p(self._lowest(costs).clamp_min(0.0))

    @torch.no_grad()
    def fit_normalizer(self, mean: torch.Tensor, cov: torch.Tensor, costs: torch.Tensor):
        """Set the input statistics from training rows: mean, cov (R, H, A), costs (R, M)."""
        d = self.spec.horizon * self.spec.action_dim
        feats = self.cost_features(costs)
        level = self._level(costs)
        feats = feats[torch.isfinite(feats)]
        logcov = cov.clamp_min(self.spec.min_cov).log().reshape(-1, d)
        for name, x in (("mean", mean.reshape(-1, d)), ("logcov", logcov)):
            getattr(self, f"{name}_loc").copy_(x.mean(0))
            # A constant input (the fixed covariance) gets scale 1: its feature is then 0.
            scale = x.std(0, unbiased=False)
            getattr(self, f"{name}_scale").copy_(torch.where(scale > 1e-6, scale, 1.0))
        if feats.numel():
            self.cost_loc.fill_(feats.mean())
            scale = feats.std(unbiased=False)
            self.cost_scale.fill_(scale if scale > 1e-6 else 1.0)
        self.level_loc.fill_(level.mean())
        scale = level.std(unbiased=False)
        self.level_scale.fill_(scale if scale > 1e-6 else 1.0)

    def inputs(
        self,
        mean: torch.Tensor,
        cov: torch.Tensor,
        costs: torch.Tensor,
        sequences: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Standardised network input (B, ``input_dim``) from mean, cov (B, H, A), costs
        (B, M) and, with ``sequence_inputs`` = K, sequences (B, K, H, A): the last K
        candidates, whose costs are the last K columns of ``costs``."""
        b = mean.shape[0]
        m = (mean.reshape(b, -1) - self.mean_loc) / self.mean_scale
        logcov = cov.clamp_min(self.spec.min_cov).log().reshape(b, -1)
        s = (logcov - self.logcov_loc) / self.logcov_scale
        c = (self.cost_features(costs) - self.cost_loc) / self.cost_scale
        c = torch.where(torch.isnan(c), torch.full_like(c, INPUT_CLIP), c)
        parts = [m, s, c]
        if self.has_level:
            parts.append((self._level(costs) - self.level_loc) / self.level_scale)
        k = self.spec.sequence_inputs
        if k:
            if sequences is None or sequences.shape[1] != k:
                raise ValueError(f"this network reads {k} candidate sequences (B, {k}, H, A)")
            seq = (sequences.reshape(b, k, -1) - self.mean_loc) / self.mean_scale
            # A candidate without a finite cost carries no information: where it lies
            # must not move the update (its cost feature already says "failed").
            finite = torch.isfinite(costs[:, costs.shape[1] - k :])[..., None]
            seq = torch.where(finite, seq, torch.zeros_like(seq))
            parts.append(seq.reshape(b, -1))
        x = torch.cat(parts, dim=-1)
        return x.clamp(-INPUT_CLIP, INPUT_CLIP)

    def from_candidates(
        self, mean: torch.Tensor, cov: torch.Tensor, costs: torch.Tensor, candidates: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`forward` from the M candidates themselves, (B, M, H, A) (or only the last
        ``sequence_inputs`` of them for a head without candidates): the sequences it reads
        and the prior are derived here, as the update rule acts."""
        k = self.spec.sequence_inputs
        prior = self.prior_input(costs, candidates) if self.uses_candidates else None
        return self(mean, cov, costs, candidates[:, -k:] if k else None, prior=prior)

    def target_loss(
        self,
        mean: torch.Tensor,
        cov: torch.Tensor,
        target_mean: torch.Tensor,
        target_cov: torch.Tensor,
    ) -> torch.Tensor:
        """Per-row imitation loss (B,): squared error of the means in standardised units
        (plus that of the log-covariances when the covariance is learned); each horizon
        step weighted by :meth:`horizon_weights`."""
        b = mean.shape[0]
        diff = (mean - target_mean).reshape(b, -1) / self.mean_scale
        err = (diff.pow(2) * self.loss_weights).mean(-1)
        if self.spec.learn_cov:
            lc = cov.clamp_min(self.spec.min_cov).log().reshape(b, -1)
            lt = target_cov.clamp_min(self.spec.min_cov).log().reshape(b, -1)
            err = err + ((lc - lt) / self.logcov_scale).pow(2).mean(-1)
        return err
