"""The sampling-based MPC controller, as a TensorDict module.

One control step (:meth:`MPCController.step`, staged so that trainers reuse each stage):

1. warm start: the distribution stored in the TensorDict is already shifted (Phi);
2. :meth:`~MPCController.propose`: sample ``U = clip(mean + sqrt(cov) * eps)`` with eps from
   the sampler, (B, N, H, A), and append the optional extra candidates (the shifted mean,
   the shifted previous best): (B, N', H, A);
3. :meth:`~MPCController.evaluate`: roll out the model and cost every candidate, (B, N');
4. update the distribution with the update rule;
5. :meth:`~MPCController.conclude`: apply the first action (of the mean, of one draw from
   the new distribution, or of the cheapest candidate) and :meth:`~MPCController.advance`:
   shift the new distribution and the cheapest candidate for the next step.

The distribution travels in the TensorDict under ``"mpc"`` (batch B), so one controller
serves any number of environments and episodes, and its state can be saved or inspected:
``("mpc", "mean")``/``("mpc", "cov")`` (B, H, A) the shifted warm start,
``("mpc", "plan")`` (B, H, A) the last solution before shifting, ``("mpc", "best")``
(B, H, A) the shifted best sample, ``("mpc", "costs")`` (B, N') the last sample costs
(:class:`~l2o.keys.MPCKeys` documents every key).

Episodes: :meth:`MPCController.reset` starts all B. Inside TorchRL loops that reset
environments themselves (``env.rollout`` with auto-reset, ``Collector``,
``MultiSyncCollector``), append TorchRL's ``InitTracker`` transform to the environment
(``TransformedEnv(env, InitTracker())``): the controller then restarts the rows whose
``is_init`` is set from the initial distribution (and the rule's initial state), keeping
the others. Without ``is_init`` only a missing ``"mpc"`` entry starts episodes (all rows).
The batch's random streams (a fresh sampler's draws, ``action: sample`` noise) are
shared and carry on across such a row reset; with a fixed sampler and ``action`` mean or
best, a restarted row acts exactly as a freshly reset controller would.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase

from l2o.config import ConfigError, build
from l2o.costs.base import Cost
from l2o.dynamics.base import Dynamics
from l2o.keys import MPCKeys
from l2o.mpc_step import Distribution, StepResult, best_index, reset_rows, row_index, uniform_bounds
from l2o.samplers.base import Sampler
from l2o.shift import Tail, shift, shift_cov
from l2o.updates.base import UpdateResult, UpdateRule


@dataclass
class MPCConfig:
    """Parameters of the controller itself (the sampler and update rule have their own)."""

    num_samples: int = 8
    """N, sampled control sequences per step."""
    horizon: int = 30
    """H, planning steps."""
    noise_std: float | list[float] = 1.0
    """Initial (and, without adaptation, fixed) sampling std per control, in action units."""
    init_mean: float | list[float] = 0.0
    """Initial mean of every step, in action units."""
    tail: Tail = "repeat"
    """Shift operator's new last step: repeat the last, zero, or the initial mean."""
    action: Literal["mean", "sample", "best"] = "mean"
    """Which first action is applied: the new mean's, a draw from the new distribution's,
    or the cheapest sample's."""
    include_mean: bool = False
    """Also evaluate the shifted mean as a candidate (one extra sample)."""
    include_best: bool = False
    """Also evaluate the previous step's best sample, shifted (one extra sample)."""
    clip_samples: bool = True
    """Clip sampled controls to the model's bounds before rolling out."""
    seed: int = 0
    """Seeds the sampler and action draws."""
    record_samples: bool = False
    """Keep the sampled controls in ``("mpc", "samples")`` for inspection (costs memory)."""
    extra: dict = field(default_factory=dict)
    """Free-form settings for plugins that extend the controller."""

    def __post_init__(self):
        if self.num_samples < 1:
            raise ConfigError(f"num_samples must be >= 1, got {self.num_samples}")
        if self.horizon < 1:
            raise ConfigError(f"horizon must be >= 1, got {self.horizon}")
        stds = self.noise_std if isinstance(self.noise_std, list) else [self.noise_std]
        if any(s <= 0 for s in stds):
            raise ConfigError(f"noise_std must be > 0, got {self.noise_std}")

    @property
    def num_extra(self) -> int:
        """X, candidates appended to the N samples: the shifted mean, the previous best."""
        return int(self.include_mean) + int(self.include_best)

    @property
    def num_candidates(self) -> int:
        """N' = N + X, the candidates the update rule reads each step."""
        return self.num_samples + self.num_extra

    def candidate_columns(self, learner_samples: int | None = None) -> torch.Tensor:
        """(M',) indices among the N' candidates of those a learner with
        ``learner_samples`` = M <= N samples reads: the first M samples, then the extra
        candidates. None: all N'."""
        m = self.num_samples if learner_samples is None else learner_samples
        extra = torch.arange(self.num_samples, self.num_candidates)
        return torch.cat([torch.arange(m), extra])


def _like(t: torch.Tensor) -> tuple[torch.device, torch.dtype]:
    return t.device, t.dtype


def _hashable(value) -> tuple:
    """A config value (a number or a list) as a dictionary key."""
    return tuple(value) if isinstance(value, list) else (value,)


def _in_place_ok(*tensors: torch.Tensor) -> bool:
    """Whether the candidates may be written into a buffer with ``out=``: not while
    autograd tracks the inputs."""
    return not (torch.is_grad_enabled() and any(t.requires_grad for t in tensors))


class MPCController(TensorDictModuleBase):
    """Sampling-based MPC over B environments.

    Built from a config by :func:`l2o.api.build_controller`, or directly from component
    objects (see ``docs/library.md``).

    Args:
        config: :class:`MPCConfig`, a mapping of its fields, or None (the defaults).
        sampler: perturbations (N, H, A); its N and H must match the config.
        dynamics: the controller's model.
        cost: total cost of sampled trajectories.
        update: the update rule.
        state_key: key of the (B, S) model state in the input TensorDict.
        context_keys: keys passed to the cost as a (B,) TensorDict (goals, obstacles...).

    Keys: :attr:`keys` (an :class:`~l2o.keys.MPCKeys`); ``is_init`` restarts rows (module
    docstring: what a TorchRL loop that resets environments needs).

    Example:
        >>> import torch
        >>> from l2o.api import build_controller
        >>> ctrl = build_controller({"task": {"name": "cartpole"},
        ...                          "controller": {"num_samples": 4, "horizon": 10}})
        >>> td = ctrl.reset(batch_size=2)
        >>> td["state"] = torch.zeros(2, 4)
        >>> td = ctrl(td)
        >>> td["action"].shape
        torch.Size([2, 1])
    """

    Keys = MPCKeys

    def __init__(
        self,
        config: MPCConfig | dict | None,
        sampler: Sampler,
        dynamics: Dynamics,
        cost: Cost,
        update: UpdateRule,
        state_key: str = "state",
        context_keys: tuple[str, ...] = (),
    ):
        super().__init__()
        if not isinstance(config, MPCConfig):  # a mapping of its fields, or None: defaults
            config = build(MPCConfig, config, prefix="controller")
        self.config = config
        self.sampler, self.dynamics, self.cost, self.update_rule = sampler, dynamics, cost, update
        self.keys = MPCKeys(state=state_key)
        self.state_key = state_key
        self.context_keys = tuple(context_keys)
        k = self.keys
        self.in_keys = [k.state, *self.context_keys, k.mpc]
        self.out_keys = [k.action, k.mpc]
        if (sampler.num_samples, sampler.horizon) != (config.num_samples, config.horizon):
            raise ConfigError(
                f"sampler is ({sampler.num_samples} samples, horizon {sampler.horizon}) but the "
                f"controller is ({config.num_samples}, {config.horizon})"
            )
        if sampler.action_dim != dynamics.action_dim:
            raise ConfigError(
                f"sampler action_dim {sampler.action_dim} != dynamics action_dim "
                f"{dynamics.action_dim}"
            )
        try:
            update.check_num_samples(config.num_candidates)
        except ValueError as exc:
            raise ConfigError(f"update: {exc}") from None
        # Name only the dimensions that disagree, so the message says what to fix.
        for what, built, have in (
            ("horizon", update.horizon, config.horizon),
            ("action_dim", update.action_dim, dynamics.action_dim),
        ):
            if built != have:
                raise ConfigError(
                    f"update rule was built for {what} {built}; the controller has {what} {have}"
                )
        self._action_generator = torch.Generator().manual_seed(config.seed + 1)
        self._candidate_buffer: torch.Tensor | None = None
        self._fused_sampler = None  # l2o.kernels.sampling_warp.Sampler, made on first use
        self._constants: dict[tuple, dict[str, torch.Tensor]] = {}
        self._layouts: dict[tuple, tuple] = {}

    # -- distribution -------------------------------------------------------------------
    @property
    def action_dim(self) -> int:
        return self.dynamics.action_dim

    def _per_action(self, value, device, dtype) -> torch.Tensor:
        t = torch.as_tensor(value, device=device, dtype=dtype)
        return t.expand(self.action_dim).clone()

    def initial_distribution(self, batch_size: int, device="cpu", dtype=torch.float32):
        """The episode's first warm start: (mean, cov), each (B, H, A)."""
        shape = (batch_size, self.config.horizon, self.action_dim)
        mean = self._per_action(self.config.init_mean, device, dtype).expand(shape).clone()
        std = self._per_action(self.config.noise_std, device, dtype)
        cov = (std**2).expand(shape).clone()
        return mean, cov

    def fresh_distribution(self, batch_size: int, device="cpu", dtype=torch.float32):
        """The episode's first :class:`~l2o.mpc_step.Distribution`: the initial (mean, cov),
        best = mean, and the rule's initial state."""
        mean, cov = self.initial_distribution(batch_size, device, dtype)
        state = self.update_rule.initial_state(batch_size, device, dtype)
        return Distribution(mean, cov, mean.clone(), state)

    @staticmethod
    def _mpc_entry(dist: Distribution, batch_size) -> TensorDict:
        mpc = TensorDict({"mean": dist.mean, "cov": dist.cov, "best": dist.best}, batch_size)
        if dist.update_state is not None:
            mpc.set("update_state", dist.update_state)
        return mpc

    def _layout(self, tensordict: TensorDictBase):
        """(B, device, dtype) of a TensorDict's episodes (dtype: its state's)."""
        dtype = torch.float32
        if self.keys.state in tensordict.keys(True):
            dtype = tensordict.get(self.keys.state).dtype
        return tensordict.batch_size[0], tensordict.device or "cpu", dtype

    def reset(
        self, tensordict: TensorDictBase | None = None, batch_size: int | None = None
    ) -> TensorDictBase:
        """Start new episodes: write a fresh ``"mpc"`` entry (and the update's own state),
        and restart the sampler's and the action draws' random streams.

        Give either a TensorDict with batch size (B,) (e.g. from ``env.reset()``) or B.
        """
        if tensordict is None:
            if batch_size is None:
                raise ValueError("give a tensordict or a batch_size")
            tensordict = TensorDict({}, batch_size=[batch_size])
        b, device, dtype = self._layout(tensordict)
        dist = self.fresh_distribution(b, device, dtype)
        tensordict.set(self.keys.mpc, self._mpc_entry(dist, [b]))
        self.sampler.reset()
        self._action_generator.manual_seed(self.config.seed + 1)
        return tensordict

    def begin_episodes(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Start the episodes that begin at this step: all of them (:meth:`reset`) when the
        ``"mpc"`` entry is missing, else the rows whose ``is_init`` (B, 1) is set (their
        warm start and rule state become the initial ones; the other rows keep theirs).
        Called by :meth:`forward` before every step."""
        k = self.keys
        if tensordict.get(k.mpc, None) is None:  # a lookup, cheaper than a keys view
            return self.reset(tensordict)
        is_init = tensordict.get(k.is_init, None)
        if is_init is None:
            return tensordict
        b, device, dtype = self._layout(tensordict)
        mpc = tensordict.get(k.mpc)
        current = Distribution.from_mpc(mpc)
        fresh = self.fresh_distribution(b, current.mean.device, current.mean.dtype)
        dist = reset_rows(is_init.reshape(b), fresh, current)
        # a new entry: the old one's nested tensors may be shared with other TensorDicts
        mpc = mpc.exclude("mean", "cov", "best", "update_state")
        mpc.update(self._mpc_entry(dist, [b]))
        tensordict.set(k.mpc, mpc)
        return tensordict

    # -- the pieces of one step, public for trainers and inspection ---------------------
    def perturbations(self, batch_size: int, device, dtype) -> torch.Tensor:
        """eps, (N, H, A) for a fixed sampler or (B, N, H, A) for a fresh one."""
        if self.sampler.fixed:
            return self.sampler.sample(device=device, dtype=dtype)
        return self.sampler.sample_batch(batch_size, device=device, dtype=dtype)

    def sample_controls(
        self,
        mean: torch.Tensor,
        cov: torch.Tensor,
        eps: torch.Tensor | None = None,
        bounds: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """U = clip(mean + sqrt(cov) * eps): mean, cov (B, H, A) -> (B, N, H, A).

        ``bounds`` = (low, high), each (A,) on the mean's device and dtype (default: the
        model's bounds, converted on every call).
        """
        if eps is None:
            eps = self.perturbations(mean.shape[0], mean.device, mean.dtype)
        controls = mean[:, None] + cov.sqrt()[:, None] * eps
        if self.config.clip_samples:
            low, high = bounds if bounds is not None else self._bounds(mean)
            controls = torch.maximum(torch.minimum(controls, high), low)
        return controls

    def _sample_into(self, out, mean, cov, eps, bounds) -> torch.Tensor:
        """:meth:`sample_controls` written into ``out`` (B, N, H, A), without temporaries
        (the same operations in the same order, so the same values); on the CPU in one
        pass (:mod:`l2o.kernels.sampling_warp`) where the bounds are one nonzero scalar
        pair (or there is no clip) and the tensors are float32."""
        if out.is_cpu and out.dtype == torch.float32 and not eps.requires_grad:
            scalar = None
            if self.config.clip_samples:
                scalar = uniform_bounds(*(bounds if bounds is not None else self._bounds(mean)))
                scalar = None if scalar is None or 0.0 in scalar else scalar
            if scalar is not None or not self.config.clip_samples:
                sampler = self._fused_sampler
                if sampler is None:  # imported here, not per step: Warp loads only if used
                    from l2o.kernels.sampling_warp import Sampler

                    sampler = self._fused_sampler = Sampler()
                scale = cov.sqrt()
                if sampler.fits(out, scale, mean, eps):
                    return sampler(out, scale, mean, eps, scalar)
        torch.mul(cov.sqrt()[:, None], eps, out=out)
        out.add_(mean[:, None])
        if self.config.clip_samples:
            low, high = bounds if bounds is not None else self._bounds(mean)
            if out.is_cpu and (scalar := uniform_bounds(low, high)) is not None:
                # one bound for every control: the scalar clamp (3x faster than two
                # broadcast passes) gives max(min(u, high), low) exactly when low <= high
                return out.clamp_(*scalar)
            # bounds laid out as (H, A), so that the passes run over whole rows
            h, a = out.shape[-2:]
            torch.minimum(out, high.expand(h, a).contiguous(), out=out)
            torch.maximum(out, low.expand(h, a).contiguous(), out=out)
        return out

    def _bounds(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The model's (low, high) control bounds, each (A,), on ``like``'s device/dtype."""
        return self.dynamics.action_low.to(like), self.dynamics.action_high.to(like)

    def candidates(self, controls: torch.Tensor, mean: torch.Tensor, best: torch.Tensor):
        """Append the optional extra candidates: (B, N, H, A) -> (B, N', H, A)."""
        extra = []
        if self.config.include_mean:
            extra.append(mean[:, None])
        if self.config.include_best:
            extra.append(best[:, None])
        return torch.cat([controls, *extra], dim=1) if extra else controls

    def evaluate(
        self, state: torch.Tensor, controls: torch.Tensor, context: TensorDictBase | None
    ) -> torch.Tensor:
        """Total model cost of each candidate: state (B, S), controls (B, N, H, A) -> (B, N)."""
        return self.dynamics.rollout_cost(state, controls, self.cost, context)

    def context(self, tensordict: TensorDictBase) -> TensorDictBase | None:
        """The cost's per-environment context, (B,), or None when the task has none."""
        if not self.context_keys:
            return None
        return tensordict.select(*self.context_keys)

    def action_noise(self, batch_size: int, device, dtype) -> torch.Tensor:
        """Standard-normal draw for ``action: sample``, (B, A), from the controller's own
        (CPU) generator, then moved to ``device``."""
        noise = torch.randn(
            (batch_size, self.action_dim), generator=self._action_generator, dtype=dtype
        )
        return noise.to(device)

    def first_action(
        self,
        mean: torch.Tensor,
        cov: torch.Tensor,
        controls: torch.Tensor,
        index: torch.Tensor,
        noise: torch.Tensor | None = None,
        bounds: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """The applied action, (B, A), per ``config.action``.

        Args:
            mean: (B, H, A) the new distribution's mean.
            cov: (B, H, A) its diagonal covariance.
            controls: (B, N', H, A) the candidates.
            index: (B,) the best candidate's index (:func:`~l2o.mpc_step.best_index`), the
                one ``action: best`` applies.
            noise: (B, A) the standard-normal draw of ``action: sample`` (default: drawn
                here with :meth:`action_noise`).
            bounds: as in :meth:`sample_controls`.
        """
        if self.config.action == "mean":
            return mean[:, 0]
        if self.config.action == "best":
            return controls[row_index(controls), index, 0]
        if noise is None:
            noise = self.action_noise(mean.shape[0], mean.device, mean.dtype)
        action = mean[:, 0] + cov[:, 0].sqrt() * noise
        low, high = bounds if bounds is not None else self._bounds(mean)
        return torch.maximum(torch.minimum(action, high), low)

    def step_constants(self, device, dtype) -> dict[str, torch.Tensor]:
        """The per-step constants of :meth:`step` on ``device``/``dtype``: the model's
        control bounds ``low``/``high`` (A,), the tail fill ``fill`` (A,) and the initial
        variance ``init_cov`` (A,). Built once per device, dtype and config values (the
        model's bounds are read then), then reused."""
        cfg = self.config
        key = (str(device), dtype, _hashable(cfg.init_mean), _hashable(cfg.noise_std))
        cached = self._constants.get(key)
        if cached is None:
            cached = self._constants[key] = self._build_constants(device, dtype)
        return cached

    def _build_constants(self, device, dtype) -> dict[str, torch.Tensor]:
        like = torch.empty(0, device=device, dtype=dtype)
        low, high = self._bounds(like)
        return {
            "low": low,
            "high": high,
            "fill": self._per_action(self.config.init_mean, device, dtype),
            "init_cov": self._per_action(self.config.noise_std, device, dtype) ** 2,
        }

    # -- the stages of one step -----------------------------------------------------------
    def propose(
        self,
        dist: Distribution,
        eps: torch.Tensor | None = None,
        bounds: tuple[torch.Tensor, torch.Tensor] | None = None,
        out: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The step's candidates, (B, N', H, A): N samples around ``dist`` (eps (N, H, A) or
        (B, N, H, A), default :meth:`perturbations`), then the extra candidates; written
        into ``out`` (B, N', H, A) when given, else into a new tensor."""
        mean = dist.mean
        if eps is None:
            eps = self.perturbations(mean.shape[0], mean.device, mean.dtype)
        cov, best = dist.cov, dist.best
        inputs = (mean, cov, best, eps)  # their layout's key, spelt out (cheaper per step)
        key = (mean.shape, mean.stride(), mean.dtype, cov.shape, cov.stride(), cov.dtype,
               best.shape, best.stride(), best.dtype, eps.shape, eps.stride(), eps.dtype,
               mean.device)  # fmt: skip
        layout = self._layouts.get(key)
        if layout is None or not _in_place_ok(*inputs):
            # the plain expression: its result's memory layout (which the later sums
            # follow) is learnt here once per input layout, and the buffer copies it
            samples = self.sample_controls(mean, dist.cov, eps, bounds)
            result = self.candidates(samples, mean, dist.best)
            self._layouts[key] = (result.shape, result.stride(), result.dtype)
            return result
        shape, stride, dtype = layout
        if out is None or out.shape != shape or out.stride() != stride or out.dtype != dtype:
            out = torch.empty_strided(shape, stride, dtype=dtype, device=mean.device)
        n = eps.shape[-3]
        self._sample_into(out[:, :n], mean, dist.cov, eps, bounds)
        if self.config.include_mean:
            out[:, n] = mean
            n += 1
        if self.config.include_best:
            out[:, n] = dist.best
        return out

    def advance(
        self,
        mean: torch.Tensor,
        cov: torch.Tensor,
        best: torch.Tensor,
        update_state: TensorDictBase | None = None,
        constants: dict[str, torch.Tensor] | None = None,
    ) -> Distribution:
        """The next step's warm start: the new ``mean``, ``cov`` and this step's ``best``
        candidate, each (B, H, A), shifted by Phi with ``config.tail`` (the covariance's
        new last step is the initial variance where the mean's is zero)."""
        c = constants if constants is not None else self.step_constants(mean.device, mean.dtype)
        tail = self.config.tail
        return Distribution(
            shift(mean, tail, c["fill"]),
            shift_cov(cov, tail, c["init_cov"]),
            shift(best, tail, c["fill"]),
            update_state,
        )

    def conclude(
        self,
        dist: Distribution,
        controls: torch.Tensor,
        costs: torch.Tensor,
        result: UpdateResult,
        noise: torch.Tensor | None = None,
        constants: dict[str, torch.Tensor] | None = None,
        columns: torch.Tensor | None = None,
        use_expert: torch.Tensor | None = None,
    ) -> StepResult:
        """Finish a step from the update's ``result``: the best candidate, the applied
        action and the next warm start.

        Args:
            dist: the step's warm start (:class:`~l2o.mpc_step.Distribution`).
            controls: (B, N', H, A) its candidates.
            costs: (B, N') their costs.
            result: the new distribution (an update rule's, or one mixed from several).
            noise: as in :meth:`step`.
            constants: as in :meth:`step`.
            columns: (M',) the candidates the acting optimizer saw
                (:func:`~l2o.mpc_step.best_index`; default: all).
            use_expert: (B,) bool, rows acted on by the expert, which saw all candidates.
        """
        c = constants if constants is not None else self.step_constants(*_like(dist.mean))
        idx = best_index(costs, columns, use_expert)
        action = self.first_action(
            result.mean, result.cov, controls, idx, noise, (c["low"], c["high"])
        )
        best_now = controls[row_index(controls), idx]
        return StepResult(
            action=action,
            next=self.advance(result.mean, result.cov, best_now, result.state, c),
            plan=result.mean,
            costs=costs,
            candidates=controls,
            all_nonfinite=result.all_nonfinite,
            best_index=idx,
        )

    def step(
        self,
        state: torch.Tensor,
        context: TensorDictBase | None,
        dist: Distribution,
        eps: torch.Tensor | None = None,
        noise: torch.Tensor | None = None,
        constants: dict[str, torch.Tensor] | None = None,
        work: torch.Tensor | None = None,
    ) -> StepResult:
        """One MPC step on plain tensors, the whole of :meth:`forward`'s tensor work.

        No host synchronisation when ``eps``, ``noise`` (for ``action: sample``) and
        ``constants`` are given, so :class:`~l2o.cuda_graph.CudaGraphController` captures
        it in one CUDA graph; left out, they are made here exactly as :meth:`forward` does.

        Args:
            state: (B, S) model states.
            context: the cost's (B,) TensorDict, or None.
            dist: the shifted warm start, previous best and rule state.
            eps: perturbations, (N, H, A) or (B, N, H, A) (default :meth:`perturbations`).
            noise: (B, A) standard-normal draw of ``action: sample`` (default
                :meth:`action_noise`; unused for the other actions).
            constants: :meth:`step_constants` (default: built now).
            work: (B, N', H, A) buffer the candidates are written into (default: a new
                tensor); the result's ``candidates`` is then this buffer.
        """
        c = constants if constants is not None else self.step_constants(*_like(dist.mean))
        controls = self.propose(dist, eps, (c["low"], c["high"]), out=work)
        costs = self.evaluate(state, controls, context)
        result = self.update_rule.update(dist.mean, dist.cov, costs, controls, dist.update_state)
        return self.conclude(dist, controls, costs, result, noise, c)

    # -- one control step ---------------------------------------------------------------
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """One MPC step on a (B,) TensorDict holding the state (and context, and "mpc");
        rows that start an episode are restarted first (:meth:`begin_episodes`)."""
        k = self.keys
        self.begin_episodes(tensordict)
        dist = Distribution.from_mpc(tensordict.get(k.mpc))
        record = self.config.record_samples
        # The candidates stay inside this call unless recorded, so on the CPU they reuse
        # one buffer between steps (a fresh one of tens of MB costs more in page faults
        # than the sampling itself).
        work = None if record or not dist.mean.is_cpu else self._candidate_buffer
        result = self.step(tensordict.get(k.state), self.context(tensordict), dist, work=work)
        if not record and result.candidates.is_cpu:  # past nn.Module's slower __setattr__
            object.__setattr__(self, "_candidate_buffer", result.candidates)
        out = result.outputs(record)
        action = out.pop("action")
        # made on the TensorDict's device: set() would otherwise copy the entry to move it
        mpc = TensorDict(out, batch_size=tensordict.batch_size, device=tensordict.device)
        tensordict.set(k.mpc, mpc)
        tensordict.set(k.action, action)
        return tensordict

    def cuda_graph(self, **kwargs):
        """This controller with its step captured in one CUDA graph and replayed
        (:class:`~l2o.cuda_graph.CudaGraphController`; keyword arguments go to it)."""
        from l2o.cuda_graph import CudaGraphController

        return CudaGraphController(self, **kwargs)
