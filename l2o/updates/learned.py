"""The learned update rule (the paper's eq. ``learned_update_final``) and its ablations.

The network m_phi sees the whole horizon at once:

    g_mu, g_sigma, h_mu, h_sigma = m_phi(mu~, Sigma~, C(1:M))
    mu    = (1 - g_mu)    * mu~    + g_mu    * h_mu
    Sigma = (1 - g_sigma) * Sigma~ + g_sigma * h_sigma      (only with ``learn_cov``)

with sigmoid gates. Its inputs are the flattened shifted mean (H * A), the flattened
shifted covariance (H * A, as log-variance) and the M sample costs, each standardised with
statistics of the training set that live in the network's buffers (so they travel with the
weights in every checkpoint). The samples themselves are not an input: with a fixed sample
set they are a deterministic function of (mu~, Sigma~).

Plugins:

* ``learned`` -- the gated network on costs (the paper's choice);
* ``learned_plain`` -- ablation: an ungated MLP, mu = h_mu;
* ``learned_weights`` -- ablation: softmax sample weights instead of costs as input;
* ``learned_residual`` -- beyond the paper: the M-sample MPPI step plus a learned
  correction, mu = sum_i w_i U_i + delta_phi (weights w at ``temperature``, read as the
  input too). The correction's last layer starts at zero, so before training the rule
  *is* MPPI at that temperature, and a trainer that keeps its validation-best network
  never ends worse than MPPI on the imitation loss.
* ``learned_choice`` -- beyond the paper: the new mean is one of the M candidates, the
  one with the highest score l_i = -s * c_i + delta_phi_i (c: the step's costs scaled to
  [0, 1]; s = 1 / ``temperature`` at initialisation, learned; delta_phi zero at
  initialisation, so the untrained rule takes the lowest-cost candidate, MPPI's step as
  its temperature goes to 0). Trained by cross-entropy toward the candidate nearest the
  expert's new mean: a regression onto an expert whose choice the M costs cannot predict
  averages its possible choices (around an obstacle: left and right give straight on),
  a classifier still commits to one candidate. An ablation that fails as measured: on
  Franka Obstacles the candidate nearest the expert is mostly the shifted mean, so the
  chooser learns to keep its plan and stalls (README, session 11).

``learned_residual`` with ``correction: orthogonal`` keeps all of MPPI's step and learns
only a part orthogonal to it (:func:`orthogonal_part`): a squared-error fit of the free
correction, from inputs that predict the expert only in part, learns to shorten MPPI's
step, and with it to take less of the expert's step than MPPI does.

``learned_residual`` with ``modes`` = K > 1 proposes K corrections with a score each and
acts on the best-scored one, trained winner-takes-all: another way to commit to one of
the expert's possible choices, which keeps MPPI as its untrained rule.

:class:`UpdateNet` is a plain ``torch.nn.Module`` on tensors; the :class:`LearnedUpdate`
rule around it is the TensorDict boundary. A checkpoint is a dict with ``"meta"`` (the
dimensions and architecture) and ``"model"`` (the network's state dict); trainers write it
with :func:`save_checkpoint` and a config loads it by path::

    update: {name: learned, checkpoint: runs/train_cartpole_l2o/M4/final.pt}

(for an evaluation over several sample counts, the trainers' ``learned.yaml`` names the
checkpoint of each count; give it as the method's ``tuned`` file).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import torch
from torch import nn

from l2o.config import ConfigError
from l2o.updates.base import UpdateRule
from l2o.updates.mppi import softmax_weights

logger = logging.getLogger(__name__)

#: Version tag of the checkpoint layout written by :func:`save_checkpoint`.
CHECKPOINT_FORMAT = "l2o-learned-update/1"
#: Standardised network inputs are clipped to this range; a +inf cost maps to the top.
INPUT_CLIP = 10.0
#: Weight of the non-winning proposals' error in the winner-takes-all loss (``modes`` > 1).
RELAXED_WTA = 0.05

CostInput = Literal["costs", "weights"]
CostNorm = Literal["dataset", "relative", "minmax"]
Prior = Literal["none", "mppi", "choice"]
Correction = Literal["free", "orthogonal"]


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
    """K: also read the control sequences of the last K candidates. The samples are a
    function of (mean, cov), but an appended previous-best candidate is not."""
    temperature: float = 1.0
    """Softmax temperature of the "weights" input (and of the "mppi" prior)."""
    prior: Prior = "none"
    """"none": the gated or plain proposal h_mu; "mppi": mu = MPPI's weighted mean of all
    M candidates at ``temperature`` plus the network's correction (ungated; zero at
    initialisation). The candidates are an input of :meth:`UpdateNet.prior_mean`, not of
    the MLP. "choice": mu = the candidate U_j, j = argmax_i l_i, l_i = -s * c_i +
    delta_i (``learned_choice``; the MLP outputs the M scores delta)."""
    modes: int = 1
    """K proposals of the "mppi" prior's correction, each with a score; the rule acts on
    the best-scored one and is trained winner-takes-all (K = 1: one correction, squared
    error)."""
    correction: Correction = "free"
    """The "mppi" prior's correction: "free" (any vector), or "orthogonal": its component
    along MPPI's own step (prior - shifted mean, in the standardised units of the loss)
    is removed row by row, so the rule takes all of MPPI's step and adds only a sideways
    part; it cannot shorten or cancel MPPI's step (see :func:`orthogonal_part`)."""
    loss_decay: float = 1.0
    """Weight of horizon step t in the mean's squared error: ``loss_decay ** t``,
    normalised to mean 1 over the horizon (1: every step alike, the paper's loss; below
    1: the first actions, the executed one first, count more)."""
    min_cov: float = 1e-6
    """Floor on a learned covariance."""


class UpdateNet(nn.Module):
    """m_phi: a 2-hidden-layer ReLU MLP with dropout, over the whole horizon jointly.

    Normalisation statistics are buffers (``*_loc``/``*_scale``), set from training data
    with :meth:`fit_normalizer`, so a state dict round trip restores them with the weights.

    Shapes: B batch, H horizon, A action dim, M samples, D = H * A.
    """

    def __init__(self, spec: NetSpec):
        super().__init__()
        self.spec = spec
        d = spec.horizon * spec.action_dim
        #: True when the input carries the "minmax" absolute-level feature.
        self.has_level = spec.cost_norm == "minmax" and spec.cost_input == "costs"
        #: Input width: mean, log-cov, M cost features, (level), K sequences.
        self.input_dim = 2 * d + spec.num_samples + self.has_level + spec.sequence_inputs * d
        heads = 2 if spec.gated else 1  # (h, g) or h only
        out = heads * d * (2 if spec.learn_cov else 1)
        if spec.prior == "choice":
            out = spec.num_samples  # one score per candidate
        if spec.modes > 1:
            if spec.prior != "mppi":
                raise ValueError("modes > 1 needs the mppi prior (learned_residual)")
            out = spec.modes * (d + 1)  # K corrections and their K scores
        self.mlp = nn.Sequential(
            nn.Linear(self.input_dim, spec.hidden),
            nn.ReLU(),
            nn.Dropout(spec.dropout),
            nn.Linear(spec.hidden, spec.hidden),
            nn.ReLU(),
            nn.Dropout(spec.dropout),
            nn.Linear(spec.hidden, out),
        )
        if spec.prior != "none" and (spec.gated or spec.learn_cov):
            raise ValueError(f"the {spec.prior} prior is an ungated, mean-only update")
        # Start near "keep the warm start, propose the shifted mean": small last layer;
        # with a prior, exactly the prior (MPPI, or its lowest-cost candidate).
        with torch.no_grad():
            self.mlp[-1].weight.mul_(0.1 if spec.prior == "none" else 0.0)
            self.mlp[-1].bias.zero_()
            if spec.modes > 1:
                # Proposals 2..K start apart (small random weights) so that winner-takes-all
                # can give them different modes; proposal 1 and the scores start at zero,
                # so the untrained rule (ties go to the first) is still exactly MPPI.
                rows = slice(d, spec.modes * d)
                self.mlp[-1].weight[rows].normal_(0.0, 1e-3)
        if spec.prior == "choice":
            # log s: the weight of the scaled costs in the scores, 1 / temperature at first.
            self.log_cost_scale = nn.Parameter(torch.tensor(-math.log(spec.temperature)))
        # Not persistent: a function of the spec, so older checkpoints load unchanged.
        self.register_buffer("loss_weights", self.horizon_weights(spec), persistent=False)
        for name, size in (("mean", d), ("logcov", d), ("cost", 1), ("level", 1)):
            self.register_buffer(f"{name}_loc", torch.zeros(size))
            self.register_buffer(f"{name}_scale", torch.ones(size))

    @staticmethod
    def horizon_weights(spec: NetSpec) -> torch.Tensor:
        """Per-entry weights (H * A,) of the mean's squared error: ``loss_decay ** t`` for
        each of step t's A entries, normalised to mean 1."""
        steps = spec.loss_decay ** torch.arange(spec.horizon, dtype=torch.float64)
        steps = steps / steps.mean()
        return steps.repeat_interleave(spec.action_dim).float()

    # -- inputs -------------------------------------------------------------------------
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
        (B, M) and, with ``sequence_inputs`` = K, sequences (B, K, H, A)."""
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
            parts.append(seq.reshape(b, -1))
        x = torch.cat(parts, dim=-1)
        return x.clamp(-INPUT_CLIP, INPUT_CLIP)

    # -- the update ---------------------------------------------------------------------
    def prior_mean(self, costs: torch.Tensor, candidates: torch.Tensor) -> torch.Tensor:
        """The "mppi" prior: sum_i w_i U_i with w = softmax(-costs / temperature).

        Args:
            costs: (B, M) costs of all M candidates (+inf: weight 0).
            candidates: (B, M, H, A) their control sequences.
        Returns:
            (B, H, A).
        """
        w = softmax_weights(costs, self.spec.temperature)
        return torch.einsum("bm,bmha->bha", w, candidates)

    def choice_scores(
        self,
        mean: torch.Tensor,
        cov: torch.Tensor,
        costs: torch.Tensor,
        sequences: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The "choice" prior's candidate scores l_i = -s * c_i + delta_i, (B, M), from the
        inputs of :meth:`forward`; a failed (+inf cost) candidate scores -inf."""
        delta = self.mlp(self.inputs(mean, cov, costs, sequences))
        scores = delta - self.log_cost_scale.exp() * self._minmax(costs)
        return scores.masked_fill(~torch.isfinite(costs), -torch.inf)

    def choice_targets(
        self, costs: torch.Tensor, candidates: torch.Tensor, target_mean: torch.Tensor
    ) -> torch.Tensor:
        """Index of the candidate nearest the expert's new mean in the loss's standardised
        units, (B,) long, among those with a finite cost (any, if none has one).

        Args:
            costs: (B, M); candidates: (B, M, H, A); target_mean: (B, H, A).
        """
        b, m = costs.shape
        diff = (candidates - target_mean[:, None]).reshape(b, m, -1) / self.mean_scale
        dist = diff.pow(2).sum(-1)
        usable = torch.isfinite(costs) | ~torch.isfinite(costs).any(-1, keepdim=True)
        return dist.masked_fill(~usable, torch.inf).argmin(-1)

    @staticmethod
    def choice_loss(scores: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        """Per-row cross-entropy (B,) of the scores (B, M) against target indices (B,)."""
        return nn.functional.cross_entropy(scores, targets, reduction="none")

    def forward(
        self,
        mean: torch.Tensor,
        cov: torch.Tensor,
        costs: torch.Tensor,
        sequences: torch.Tensor | None = None,
        prior: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """New (mean, cov), each (B, H, A), from shifted mean, cov (B, H, A), costs (B, M)
        (and the last K candidates' sequences (B, K, H, A) when the spec reads them; the
        "mppi" prior's :meth:`prior_mean` (B, H, A), or for "choice" all M candidates
        (B, M, H, A), when the spec has one)."""
        if self.spec.prior == "choice":
            if prior is None:
                raise ValueError("this network picks a candidate: pass prior (B, M, H, A)")
            pick = self.choice_scores(mean, cov, costs, sequences).argmax(-1)
            return prior[torch.arange(prior.shape[0], device=pick.device), pick], cov
        out = self.mlp(self.inputs(mean, cov, costs, sequences))
        d = self.spec.horizon * self.spec.action_dim
        shape = mean.shape
        chunks = out.split(d, dim=-1)
        if self.spec.prior == "mppi":
            if prior is None:
                raise ValueError("this network corrects MPPI's step: pass prior (B, H, A)")
            if self.spec.modes > 1:
                proposals, scores = self._proposals(out, prior, mean)
                pick = scores.argmax(-1)
                return proposals[torch.arange(pick.shape[0], device=pick.device), pick], cov
            # The correction in the mean's standardised units (no offset: zero is MPPI).
            correction = self._constrain(chunks[0], mean, prior)
            return prior + (correction * self.mean_scale).reshape(shape), cov
        # Proposals live in standardised units: denormalise with the input statistics so
        # the network's output scale matches its inputs' at initialisation.
        h_mu = (chunks[0] * self.mean_scale + self.mean_loc).reshape(shape)
        if self.spec.gated:
            g_mu = torch.sigmoid(chunks[1]).reshape(shape)
            new_mean = (1.0 - g_mu) * mean + g_mu * h_mu
        else:
            new_mean = h_mu
        if not self.spec.learn_cov:
            return new_mean, cov
        k = 2 if self.spec.gated else 1
        h_logcov = chunks[k] * self.logcov_scale + self.logcov_loc
        h_sigma = h_logcov.clamp(max=30.0).exp().reshape(shape)
        if self.spec.gated:
            g_sigma = torch.sigmoid(chunks[k + 1]).reshape(shape)
            new_cov = (1.0 - g_sigma) * cov + g_sigma * h_sigma
        else:
            new_cov = h_sigma
        return new_mean, new_cov.clamp_min(self.spec.min_cov)

    def from_candidates(
        self, mean: torch.Tensor, cov: torch.Tensor, costs: torch.Tensor, candidates: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`forward` from the M candidates themselves, (B, M, H, A) (or only the last
        ``sequence_inputs`` of them for a network without a prior): the sequences it reads
        and the prior (MPPI's step, or the candidates to pick from) are derived here, as
        the update rule acts."""
        k = self.spec.sequence_inputs
        prior = None
        if self.spec.prior == "choice":
            prior = candidates
        elif self.spec.prior == "mppi":
            prior = self.prior_mean(costs, candidates)
        return self(mean, cov, costs, candidates[:, -k:] if k else None, prior=prior)

    def _proposals(self, out: torch.Tensor, prior: torch.Tensor, mean: torch.Tensor):
        """The K proposals (B, K, H, A) = prior + correction_k and their scores (B, K),
        from the MLP's raw output (B, K * (D + 1)) and the shifted mean (B, H, A)."""
        b, k = out.shape[0], self.spec.modes
        d = self.spec.horizon * self.spec.action_dim
        corrections = self._constrain(out[:, : k * d].reshape(b, k, d), mean, prior)
        corrections = (corrections * self.mean_scale).reshape(b, k, *prior.shape[1:])
        return prior[:, None] + corrections, out[:, k * d :]

    def _constrain(
        self, correction: torch.Tensor, mean: torch.Tensor, prior: torch.Tensor
    ) -> torch.Tensor:
        """The "mppi" prior's correction (B, D) or (B, K, D) in standardised units, as the
        spec's ``correction`` allows it; mean, prior (B, H, A)."""
        if self.spec.correction == "free":
            return correction
        b = mean.shape[0]
        mppi_step = (prior - mean).reshape(b, -1) / self.mean_scale
        if correction.dim() == 3:
            mppi_step = mppi_step[:, None]
        return orthogonal_part(correction, mppi_step)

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
        """The training loss per row (B,), from :meth:`forward`'s inputs and the expert's
        new mean and cov (B, H, A):

        * default: :meth:`target_loss` of the new mean;
        * ``modes`` = K > 1, winner-takes-all: the squared error of the proposal nearest
          the target, plus the cross-entropy of the scores against that proposal, plus
          ``RELAXED_WTA`` times the other proposals' mean error (so none is left behind);
        * "choice": the cross-entropy of the candidate scores against the candidate
          nearest the target; ``prior`` then holds those indices (B,) long
          (:meth:`choice_targets`), not the candidates.
        """
        if self.spec.prior == "choice":
            return self.choice_loss(self.choice_scores(mean, cov, costs, sequences), prior)
        if self.spec.modes > 1:
            out = self.mlp(self.inputs(mean, cov, costs, sequences))
            proposals, scores = self._proposals(out, prior, mean)
            b, k = scores.shape
            diff = (proposals - target_mean[:, None]).reshape(b, k, -1) / self.mean_scale
            err = (diff.pow(2) * self.loss_weights).mean(-1)  # (B, K)
            best = err.detach().argmin(-1)
            nearest = err.gather(1, best[:, None])[:, 0]
            others = (err.sum(-1) - nearest) / max(k - 1, 1)
            return nearest + RELAXED_WTA * others + self.choice_loss(scores, best)
        new_mean, new_cov = self(mean, cov, costs, sequences, prior)
        return self.target_loss(new_mean, new_cov, target_mean, target_cov)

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


def orthogonal_part(vector: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
    """``vector`` minus its projection on ``direction``, over the last dimension:
    v - (<v, d> / |d|^2) d; a zero direction leaves v unchanged. Shapes (..., D),
    broadcast against each other.

    Why a correction of MPPI's step is made orthogonal to it: with inputs that predict
    the expert's step e only in part, a squared-error fit of the free correction learns
    to shorten MPPI's step m (on Franka Obstacles at 32-64 samples the corrected step
    takes less of e than m alone, README session 12). A correction c orthogonal to m
    cannot: the rule's step is m + c with <m + c, m> = |m|^2, and the loss-optimal c,
    the orthogonal part of E[e | inputs], adds |P E[e | inputs]|^2 >= 0 to <step, E[e]>,
    so on the training distribution the gain is at least MPPI's.
    """
    dd = direction.pow(2).sum(-1, keepdim=True)
    coef = (vector * direction).sum(-1, keepdim=True) / dd.clamp_min(1e-12)
    return vector - torch.where(dd > 0, coef, torch.zeros_like(coef)) * direction


def step_gain(
    new_mean: torch.Tensor,
    mean: torch.Tensor,
    target_mean: torch.Tensor,
    scale: torch.Tensor | None = None,
) -> torch.Tensor:
    """How much of the expert's step a rule takes, on average: the scalar
    sum_b <s_b, e_b> / sum_b |e_b|^2 with s = new_mean - mean (the rule's step) and
    e = target_mean - mean (the expert's), each entry divided by ``scale``.

    1: the expert's step (plus anything orthogonal to it); 0: no part of it (keeping the
    mean, or a step uncorrelated with the expert's). Unlike the squared-error imitation
    loss it does not reward shrinking a step toward zero; against the temperature-0.01
    experts of the Franka runs it ranked MPPI's sample counts and the learners by
    closed-loop success where that loss did not (README, "What the learned step is made
    of", session 12); against a softer expert a high gain did not help: not sufficient.

    Args:
        new_mean, mean, target_mean: (B, H, A) the rule's new mean, the shifted mean it
            started from, the expert's new mean.
        scale: (H * A,) per-entry units (a network's ``mean_scale``); None: 1.
    """
    dot, expert_sq = step_dots(new_mean, mean, target_mean, scale)
    return dot / expert_sq.clamp_min(1e-300)


def step_dots(
    new_mean: torch.Tensor,
    mean: torch.Tensor,
    target_mean: torch.Tensor,
    scale: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`step_gain`'s numerator and denominator (float64 scalars), to pool over
    chunks of rows."""
    b = mean.shape[0]
    step = (new_mean - mean).reshape(b, -1).double()
    expert = (target_mean - mean).reshape(b, -1).double()
    if scale is not None:
        step, expert = step / scale.double(), expert / scale.double()
    return (step * expert).sum(), expert.pow(2).sum()


# -- checkpoints ------------------------------------------------------------------------
def checkpoint_payload(net: UpdateNet, plugin: str, extra: dict | None = None) -> dict:
    """The loadable part of a checkpoint: ``format``, ``plugin``, ``meta``, ``model``."""
    return {
        "format": CHECKPOINT_FORMAT,
        "plugin": plugin,
        "meta": asdict(net.spec),
        "model": {k: v.detach().clone() for k, v in net.state_dict().items()},
        **(extra or {}),
    }


def atomic_save(obj: Any, path: str | Path) -> Path:
    """torch.save to ``path`` via a temporary file and ``os.replace`` (never half-written)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        torch.save(obj, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def save_checkpoint(net: UpdateNet, path: str | Path, plugin: str = "learned", **extra) -> Path:
    """Write a model-only checkpoint that ``update: {name: ..., checkpoint: path}`` loads."""
    return atomic_save(checkpoint_payload(net, plugin, extra), path)


def load_checkpoint(path: str | Path) -> dict:
    """Read a checkpoint written by :func:`save_checkpoint` or a trainer."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"update.checkpoint: file not found: {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # a truncated or foreign file: say which
        raise ConfigError(f"update.checkpoint: cannot read {path}: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise ConfigError(f"update.checkpoint: {path} is not an l2o learned-update checkpoint")
    return data


# -- the update rules -------------------------------------------------------------------
@dataclass
class LearnedConfig:
    """Parameters of :class:`LearnedUpdate` (architecture fields apply only without a
    checkpoint; a checkpoint brings its own)."""

    checkpoint: str | None = None
    """Trained weights and normalisation statistics. ``{num_samples}`` in the path is
    replaced by the number of candidates the rule receives (samples plus the controller's
    extra mean/best candidates). None: an untrained network (what trainers start from)."""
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
    network cannot tell where that candidate lies). None: trainers choose from the
    controller (1 with ``include_best``, else 0); 0 outside a trainer."""
    temperature: float = 1.0
    """Softmax temperature of the weights input and of the MPPI step that
    ``learned_residual`` corrects; for ``learned_choice``, 1 / the initial weight of the
    [0, 1]-scaled costs in the candidate scores (``learned_weights``,
    ``learned_residual`` and ``learned_choice`` only)."""

    modes: int = 1
    """``learned_residual`` only: K > 1 proposals of the correction, each with a learned
    score; the rule acts on the best-scored one, trained winner-takes-all (a squared-error
    fit of an expert whose choice the costs cannot predict averages its choices: around
    an obstacle, left and right give straight on)."""

    step_scale: float = 1.0
    """At inference: act on the shifted mean plus this multiple of the learned step
    (new mean - shifted mean); 1: the trained rule. A squared-error fit of an expert
    that the inputs predict only in part shrinks its step toward zero (the loss-optimal
    length of a step whose direction has correlation rho with the expert's is rho times
    the expert's length). On Franka Obstacles at 32 samples the trained step points
    better than MPPI's at half its length (``tools/imitation_probe.py``), yet k = 2
    lowered closed-loop success (30 vs 41 % of 100 validation episodes): a dial to
    test that, not a fix. Not stored in checkpoints."""

    correction: Correction = "free"
    """``learned_residual`` only: "free" lets the learned correction be any vector;
    "orthogonal" removes its component along MPPI's own step (in the loss's
    standardised units), so the rule always takes all of MPPI's step and the fit cannot
    shrink it (the free fit does on Franka Obstacles at 32-64 samples: its step takes
    less of the expert's than MPPI's does). Measured there (behaviour cloning on 64
    episodes): on 150 test episodes 35.33 / 52.67 / 54.00 % at 16 / 32 / 64 samples,
    tuned MPPI 22.67 / 52.67 / 56.00 %; on 100 validation episodes at 32 and 64 the free
    correction scored 5-7 points below the orthogonal one (README, session 13). An
    architecture field: a checkpoint brings its own."""

    loss_decay: float = 1.0
    """Training loss only: weight ``loss_decay ** t`` on horizon step t of the mean's
    squared error (normalised to mean 1; 1: every step alike, the paper's loss). Below 1
    the fit spends its capacity on the first actions, the executed one first. Measured
    on Franka Obstacles (orthogonal correction, behaviour cloning, 100 validation
    episodes): d = 0.8 solved 51 / 54 % at 32 / 64 samples against 48 / 59 % at d = 1,
    no lift (README, session 13). An architecture field: a checkpoint brings its own."""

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
        if self.temperature <= 0:
            raise ConfigError(f"temperature must be > 0, got {self.temperature}")
        if self.sequence_inputs is not None and self.sequence_inputs < 0:
            raise ConfigError(f"sequence_inputs must be >= 0, got {self.sequence_inputs}")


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
    gated: ClassVar[bool] = True
    cost_input: ClassVar[CostInput] = "costs"
    prior: ClassVar[Prior] = "none"

    def __init__(self, config: LearnedConfig, num_samples: int, horizon: int, action_dim: int):
        super().__init__(config, num_samples, horizon, action_dim)
        if config.modes > 1 and self.prior != "mppi":
            raise ConfigError(
                f"{self.plugin}: modes = {config.modes} needs learned_residual (K proposals "
                "of its correction); use modes: 1"
            )
        if self.prior != "none" and config.learn_cov:
            raise ConfigError(
                f"{self.plugin}: learn_cov must be false (its step, from the candidates, "
                "is mean-only); use learned or learned_plain to learn the covariance"
            )
        if config.correction != "free" and self.prior != "mppi":
            raise ConfigError(
                f"{self.plugin}: correction = {config.correction!r} constrains the "
                "correction of MPPI's step; only learned_residual has one (use 'free')"
            )
        if config.checkpoint is None:
            spec = NetSpec(
                horizon=horizon,
                action_dim=action_dim,
                num_samples=num_samples,
                hidden=config.hidden,
                dropout=config.dropout,
                learn_cov=config.learn_cov,
                gated=self.gated,
                cost_input=self.cost_input,
                cost_norm=config.cost_norm,
                sequence_inputs=config.sequence_inputs or 0,
                temperature=config.temperature,
                prior=self.prior,
                modes=config.modes,
                correction=config.correction,
                loss_decay=config.loss_decay,
            )
            self.net = UpdateNet(spec)
            self.checkpoint_path: Path | None = None
        else:
            path = Path(config.checkpoint.replace("{num_samples}", str(num_samples)))
            data = load_checkpoint(path)
            self._check_dimensions(data, path, num_samples, horizon, action_dim)
            self.net = UpdateNet(NetSpec(**data["meta"]))
            self.net.load_state_dict(data["model"])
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
        has_prior = self.net.spec.prior != "none"
        if mean.dtype != dtype:  # e.g. a float64 controller around a float32 network
            mean_in, cov_in, costs = mean.to(dtype), cov.to(dtype), costs.to(dtype)
            # Only what the network reads: all candidates for the prior, else the last k.
            samples = (
                samples.to(dtype) if has_prior else samples[:, samples.shape[1] - k :].to(dtype)
            )
        else:
            mean_in, cov_in = mean, cov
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
    gated: ClassVar[bool] = False


class WeightsLearnedUpdate(LearnedUpdate):
    """Ablation: the gated network fed softmax sample weights instead of costs."""

    plugin: ClassVar[str] = "learned_weights"
    cost_input: ClassVar[CostInput] = "weights"


class ResidualLearnedUpdate(LearnedUpdate):
    """Beyond the paper: MPPI's step at ``temperature`` plus a learned correction that
    starts at zero (the network reads the softmax weights, as ``learned_weights``)."""

    plugin: ClassVar[str] = "learned_residual"
    gated: ClassVar[bool] = False
    cost_input: ClassVar[CostInput] = "weights"
    prior: ClassVar[Prior] = "mppi"


class ChoiceLearnedUpdate(LearnedUpdate):
    """Beyond the paper: the new mean is one of the M candidates, picked by learned scores
    that start as "lowest cost" (the network reads the costs; ``cost_norm: minmax`` gives
    it each step's scaled costs and their level)."""

    plugin: ClassVar[str] = "learned_choice"
    gated: ClassVar[bool] = False
    prior: ClassVar[Prior] = "choice"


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
