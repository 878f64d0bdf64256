"""Interface contracts: run a plugin through what its kind promises, before an experiment does.

``l2o plugins check NAME`` and the tests call :func:`check_plugin` (by registered name) or
:func:`check_component` (a class). Each returns a list of :class:`CheckResult`, one per
named check, so a plugin author reads exactly which promise is broken:

* every kind: the ``Config`` dataclass builds from its defaults (or from given params);
* shapes for several batch sizes B, sample counts N, horizons H (and control dims A);
* dtype and device preserved: float32 and float64 inputs give outputs of the same dtype on
  the same device;
* determinism: the same seed (samplers) or the same inputs (dynamics, costs, update rules)
  give bit-identical outputs;
* no NaN or infinity on ordinary inputs;
* purity and batch independence: inputs are not modified in place, and one environment
  (or sample) alone gives what it gets inside a batch;
* update rules also: NaN/inf costs are safe (finite output, zero weight for those samples,
  the shifted distribution kept when no cost is finite), and a recurrent state has batch B;
* tasks: the plant is a valid batched TorchRL env whose episodes do not depend on the batch
  size, and a short closed-loop run gives a (B,) bool success.

"Ordinary inputs" are small random states (``0.5 * randn``) and controls inside the
model's bounds. A component whose domain is narrower may define an optional hook, used
here when present (no base class needs it):

* ``Dynamics.example_states(batch_size, generator) -> (B, S)`` ordinary model states;
* ``Cost.example_context(batch_size) -> TensorDict | None`` the cost context, batch (B,);
* ``Cost.state_dim`` / ``Cost.action_dim`` the dims a task-specific cost expects.

Example:
    >>> from l2o.contract import check_plugin, format_results
    >>> results = check_plugin("updates", "mppi")
    >>> all(r.passed for r in results)
    True
    >>> print(format_results(results[:3]))
    PASS  import
    PASS  interface: subclasses UpdateRule
    PASS  config: defaults build
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import traceback
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch

from l2o import registry
from l2o.config import ConfigError

logger = logging.getLogger(__name__)

__all__ = [
    "CheckResult",
    "check_plugin",
    "check_component",
    "format_results",
    "CHECKERS",
]

#: (B, N, H, A) combinations every shape check runs; small so a check takes seconds.
SHAPES: tuple[tuple[int, int, int, int], ...] = ((1, 1, 1, 1), (2, 4, 5, 1), (3, 7, 9, 2))
DTYPES: tuple[torch.dtype, ...] = (torch.float32, torch.float64)


@dataclasses.dataclass(frozen=True)
class CheckResult:
    """The outcome of one named contract check."""

    name: str
    """What was checked, e.g. ``"shape: rollout (B=2, N=4, H=5)"``."""
    passed: bool
    """True when the component kept the promise."""
    message: str = ""
    """Why it failed (or a note when it passed)."""

    def __str__(self) -> str:
        status = "PASS" if self.passed else "FAIL"
        return f"{status}  {self.name}" + (f": {self.message}" if self.message else "")


class _Failed(Exception):
    """Raised inside a check to fail it with a message."""


def _expect(condition: bool, message: str) -> None:
    if not condition:
        raise _Failed(message)


class _Recorder:
    """Collects results; :meth:`check` turns any exception into a failed, named result."""

    def __init__(self):
        self.results: list[CheckResult] = []

    @contextmanager
    def check(self, name: str) -> Iterator[None]:
        try:
            yield
        except _Failed as exc:
            self.results.append(CheckResult(name, False, str(exc)))
        except Exception as exc:  # a plugin may raise anything; the report must go on
            where = _origin(exc)
            self.results.append(
                CheckResult(name, False, f"raised {type(exc).__name__}: {exc} (at {where})")
            )
        else:
            self.results.append(CheckResult(name, True))

    def failed(self, name: str, message: str) -> None:
        self.results.append(CheckResult(name, False, message))


#: Frames inside these packages are not where a plugin's mistake is.
_LIBRARIES = ("torch", "tensordict", "torchrl", "numpy", "scipy", "warp")


def _origin(exc: BaseException) -> str:
    """``file:line in function`` of the deepest frame outside the numeric libraries (the
    plugin's own line, not the torch internals where a bad shape finally broke)."""
    frames = traceback.extract_tb(exc.__traceback__)
    roots = []
    for name in _LIBRARIES:
        module = sys.modules.get(name)
        if module is not None and getattr(module, "__file__", None):
            roots.append(str(Path(module.__file__).parent))
    ours = [f for f in frames if not any(f.filename.startswith(r) for r in roots)]
    frame = (ours or frames)[-1]
    return f"{Path(frame.filename).name}:{frame.lineno} in {frame.name}"


def _shape(t: Any) -> str:
    return str(tuple(t.shape)) if isinstance(t, torch.Tensor) else type(t).__name__


def _tensor(value: Any, what: str, shape: tuple[int, ...], dtype: torch.dtype, device) -> None:
    """Fail unless ``value`` is a finite-or-not tensor of ``shape``, ``dtype`` and ``device``."""
    _expect(isinstance(value, torch.Tensor), f"{what} is {type(value).__name__}, not a tensor")
    _expect(
        tuple(value.shape) == tuple(shape), f"{what} has shape {_shape(value)}, expected {shape}"
    )
    _expect(value.dtype == dtype, f"{what} has dtype {value.dtype}, expected {dtype}")
    _expect(
        value.device.type == torch.device(device).type,
        f"{what} is on {value.device}, expected {device}",
    )


def _finite(value: torch.Tensor, what: str) -> None:
    if not torch.isfinite(value).all():
        bad = (~torch.isfinite(value)).sum().item()
        kinds = []
        if torch.isnan(value).any():
            kinds.append("NaN")
        if torch.isinf(value).any():
            kinds.append("inf")
        raise _Failed(
            f"{what} has {bad} non-finite entries ({', '.join(kinds)}) of {value.numel()}"
        )


def _same(a: torch.Tensor, b: torch.Tensor, what: str) -> None:
    """Bit-identical (NaN where NaN) outputs of two runs that should be the same."""
    _expect(a.shape == b.shape, f"{what}: shapes differ between runs, {_shape(a)} vs {_shape(b)}")
    if not torch.allclose(a, b, rtol=0.0, atol=0.0, equal_nan=True):
        diff = (torch.nan_to_num(a) - torch.nan_to_num(b)).abs().max().item()
        raise _Failed(f"{what} differs between two identical runs (max difference {diff:.3g})")


def _close(a: torch.Tensor, b: torch.Tensor, what: str) -> None:
    """Equal up to float rounding (a batch of another size may take another kernel)."""
    _expect(a.shape == b.shape, f"{what}: shape {_shape(a)} vs {_shape(b)}")
    tol = 1e-4 if a.dtype == torch.float32 else 1e-8
    if not torch.allclose(a, b, rtol=tol, atol=tol, equal_nan=True):
        diff = (torch.nan_to_num(a) - torch.nan_to_num(b)).abs().max().item()
        raise _Failed(f"{what} depends on the rest of the batch (max difference {diff:.3g})")


def _make_config(cls: type, params: Mapping[str, Any] | None, rec: _Recorder):
    name = "config: given params build" if params else "config: defaults build"
    config = None
    with rec.check(name):
        try:
            config = cls.make_config(dict(params or {}), prefix=cls.__name__)
        except ConfigError as exc:
            hint = "" if params else " (pass parameters with --param KEY=VALUE)"
            raise _Failed(f"{exc}{hint}") from None
    return config


# -- samplers ---------------------------------------------------------------------------
def check_sampler(cls: type, params=None, device="cpu") -> list[CheckResult]:
    """Contract of :class:`l2o.samplers.base.Sampler` subclasses (see the module doc)."""
    from l2o.samplers.base import Sampler

    rec = _Recorder()
    with rec.check("interface: subclasses Sampler"):
        _expect(isinstance(cls, type) and issubclass(cls, Sampler), f"{cls!r} is not a Sampler")
    config = _make_config(cls, params, rec)
    if config is None or not rec.results[0].passed:
        return rec.results

    for _, n, h, a in SHAPES:
        for dtype in DTYPES:
            with rec.check(f"shape+dtype: sample (N={n}, H={h}, A={a}, {_dt(dtype)})"):
                eps = cls(config, n, h, a, seed=0).sample(device=device, dtype=dtype)
                _tensor(eps, "sample()", (n, h, a), dtype, device)
                _finite(eps, "sample()")
        with rec.check(f"shape: sample_batch (B=3, N={n}, H={h}, A={a})"):
            eps = cls(config, n, h, a, seed=0).sample_batch(3, device=device)
            _tensor(eps, "sample_batch(3)", (3, n, h, a), torch.float32, device)
            _finite(eps, "sample_batch(3)")

    n, h, a = 16, 12, 2
    with rec.check("determinism: same seed, same perturbations"):
        first, second = cls(config, n, h, a, seed=7), cls(config, n, h, a, seed=7)
        for step in range(2):  # a fresh sampler's stream must repeat too, not only its start
            _same(
                first.sample(dtype=torch.float64),
                second.sample(dtype=torch.float64),
                f"sample() call {step + 1} with seed 7",
            )
    with rec.check("determinism: reset() restarts the stream"):
        s = cls(config, n, h, a, seed=3)
        before = s.sample(dtype=torch.float64).clone()
        s.sample(dtype=torch.float64)
        s.reset()
        _same(before, s.sample(dtype=torch.float64), "sample() after reset()")
    with rec.check("fixed: a fixed sampler repeats its set, a fresh one draws anew"):
        s = cls(config, n, h, a, seed=0)
        first = s.sample().clone()
        if s.fixed:
            _same(first, s.sample(), "second sample() of a fixed sampler")
        else:
            _expect(
                not torch.equal(first, s.sample()),
                "fixed is False but the second sample() equals the first",
            )

    with rec.check("statistics: roughly standard normal (N=512, H=16, A=2)"):
        # Loose bounds: structured sets are exactly balanced, pseudo-random ones are within
        # a few 1/sqrt(16384); a sampler scaled wrong by 2x or biased by 0.2 fails.
        eps = cls(config, 512, 16, 2, seed=0).sample(dtype=torch.float64)
        _finite(eps, "sample()")
        mean, std = eps.mean().item(), eps.std().item()
        _expect(abs(mean) < 0.15, f"overall mean {mean:.3f}, expected ~0")
        _expect(0.7 < std < 1.3, f"overall std {std:.3f}, expected ~1")
    return rec.results


def _dt(dtype: torch.dtype) -> str:
    return str(dtype).replace("torch.", "")


# -- dynamics ---------------------------------------------------------------------------
def _ordinary_states(dyn, batch: int, dtype, device, seed: int = 0) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    hook = getattr(dyn, "example_states", None)
    if callable(hook):
        states = hook(batch, gen)
    else:
        states = 0.5 * torch.randn(batch, dyn.state_dim, generator=gen, dtype=torch.float64)
    return states.to(device=device, dtype=dtype)


def _ordinary_actions(low, high, shape, dtype, device, seed: int = 1) -> torch.Tensor:
    """Controls inside the bounds: uniform where bounded, 0.5 * randn where not."""
    gen = torch.Generator().manual_seed(seed)
    low, high = low.to(torch.float64), high.to(torch.float64)
    bounded = torch.isfinite(low) & torch.isfinite(high)
    u = torch.rand(shape, generator=gen, dtype=torch.float64)
    g = 0.5 * torch.randn(shape, generator=gen, dtype=torch.float64)
    lo, hi = torch.where(bounded, low, 0.0), torch.where(bounded, high, 0.0)
    actions = torch.where(bounded, lo + (hi - lo) * u, g)
    actions = torch.maximum(torch.minimum(actions, high), low)
    return actions.to(device=device, dtype=dtype)


def check_dynamics(cls: type, params=None, device="cpu") -> list[CheckResult]:
    """Contract of :class:`l2o.dynamics.base.Dynamics` subclasses."""
    from l2o.costs.base import Cost
    from l2o.dynamics.base import Dynamics

    rec = _Recorder()
    with rec.check("interface: subclasses Dynamics"):
        _expect(isinstance(cls, type) and issubclass(cls, Dynamics), f"{cls!r} is not a Dynamics")
    config = _make_config(cls, params, rec)
    if config is None or not rec.results[0].passed:
        return rec.results
    dyn = None
    with rec.check("construct: from its config"):
        dyn = cls(config)
    if dyn is None:
        return rec.results
    with rec.check("interface: state_dim and action_dim are positive ints"):
        for attr in ("state_dim", "action_dim"):
            value = getattr(dyn, attr, None)
            _expect(isinstance(value, int) and value >= 1, f"{attr} = {value!r}")
    if not rec.results[-1].passed:
        return rec.results
    s, a = dyn.state_dim, dyn.action_dim
    with rec.check("bounds: action_low and action_high are (A,) with low <= high"):
        low, high = dyn.action_low, dyn.action_high
        _expect(tuple(low.shape) == (a,), f"action_low has shape {_shape(low)}, expected ({a},)")
        _expect(tuple(high.shape) == (a,), f"action_high has shape {_shape(high)}, expected ({a},)")
        _expect(
            bool((low <= high).all()), f"action_low {low.tolist()} > action_high {high.tolist()}"
        )
    low, high = dyn.action_low, dyn.action_high

    for b, n, h, _ in SHAPES:
        for dtype in DTYPES:
            tag = f"(B={b}, N={n}, H={h}, {_dt(dtype)})"
            with rec.check(f"shape+dtype: step {tag}"):
                x = _ordinary_states(dyn, b, dtype, device)
                u = _ordinary_actions(low, high, (b, a), dtype, device)
                nxt = dyn.step(x, u)
                _tensor(nxt, "step(state (B, S), action (B, A))", (b, s), dtype, device)
                _finite(nxt, "step()")
                xs = x[:, None].expand(b, n, s)
                us = _ordinary_actions(low, high, (b, n, a), dtype, device)
                _tensor(
                    dyn.step(xs, us),
                    "step(state (B, N, S), action (B, N, A))",
                    (b, n, s),
                    dtype,
                    device,
                )
            with rec.check(f"shape+dtype: rollout {tag}"):
                x = _ordinary_states(dyn, b, dtype, device)
                us = _ordinary_actions(low, high, (b, n, h, a), dtype, device)
                states = dyn.rollout(x, us)
                _tensor(states, "rollout()", (b, n, h, s), dtype, device)
                _finite(states, "rollout()")
    b, n, h = 3, 5, 6
    x = _ordinary_states(dyn, b, torch.float64, device)
    us = _ordinary_actions(low, high, (b, n, h, a), torch.float64, device)
    with rec.check("consistency: rollout's first step equals step()"):
        # A fast rollout that overrides the default loop must still follow step().
        first = dyn.rollout(x, us)[:, :, 0]
        ref = dyn.step(x[:, None].expand(b, n, s), us[:, :, 0])
        _expect(
            torch.allclose(first, ref, rtol=1e-5, atol=1e-6),
            f"max difference {(first - ref).abs().max().item():.3g}",
        )
    with rec.check("determinism: same inputs, same rollout"):
        _same(dyn.rollout(x, us), dyn.rollout(x, us), "rollout()")
    with rec.check("purity: rollout leaves its inputs unchanged"):
        x0, u0 = x.clone(), us.clone()
        dyn.rollout(x, us)
        _expect(torch.equal(x, x0), "rollout() modified the state in place")
        _expect(torch.equal(us, u0), "rollout() modified the actions in place")
    with rec.check("batch independence: environment 0 alone gives the same rollout"):
        # Environments are independent problems: no statistic may mix them.
        _close(dyn.rollout(x[:1], us[:1]), dyn.rollout(x, us)[:1], "rollout() of env 0")

    class _Quadratic(Cost):
        def running(self, states, actions, context):
            return states.pow(2).sum(-1) + actions.pow(2).sum(-1)

    with rec.check(f"shape: rollout_cost (B={b}, N={n}, H={h}) with a quadratic cost"):
        for dtype in DTYPES:
            c = dyn.rollout_cost(x.to(dtype), us.to(dtype), _Quadratic(None), None)
            _tensor(c, f"rollout_cost() ({_dt(dtype)})", (b, n), dtype, device)
            _finite(c, "rollout_cost()")
    return rec.results


# -- costs ------------------------------------------------------------------------------
def _uses(cost, cls: type) -> bool:
    """Whether ``cost`` is a ``cls`` or a weighted sum with a ``cls`` term."""
    if isinstance(cost, cls):
        return True
    return any(_uses(term, cls) for term in getattr(cost, "terms", ()))


def _cost_setting(cls: type):
    """The (S, A) a cost expects and the task it belongs to (for its context), if any.

    Its own ``state_dim``/``action_dim`` attributes win; else the first registered task
    whose default cost uses it; else generic dims (task-independent terms accept any).
    """
    s, a = getattr(cls, "state_dim", None), getattr(cls, "action_dim", None)
    own = isinstance(s, int) and isinstance(a, int)
    for name in registry.available("tasks"):
        try:
            task_cls = registry.load("tasks", name)
            task = task_cls(task_cls.make_config({}))
            if _uses(task.make_cost(), cls):
                dyn = task.make_dynamics()
                if own:
                    return s, a, "from the cost's state_dim/action_dim", task
                return dyn.state_dim, dyn.action_dim, f"from task {name!r}", task
        except Exception:  # a broken task must not break checking a cost
            continue
    if own:
        return s, a, "from the cost's state_dim/action_dim", None
    return 3, 2, "generic (no task uses it; set state_dim/action_dim on the class)", None


def check_cost(cls: type, params=None, device="cpu", state_dim=None, action_dim=None):
    """Contract of :class:`l2o.costs.base.Cost` subclasses."""
    from l2o.costs.base import Cost

    rec = _Recorder()
    with rec.check("interface: subclasses Cost"):
        _expect(isinstance(cls, type) and issubclass(cls, Cost), f"{cls!r} is not a Cost")
    config = _make_config(cls, params, rec)
    if config is None or not rec.results[0].passed:
        return rec.results
    cost = None
    with rec.check("construct: from its config"):
        cost = cls(config)
    if cost is None:
        return rec.results
    s, a, source, task = _cost_setting(cls)
    if state_dim is not None and action_dim is not None:
        s, a, source = state_dim, action_dim, "given"
    rec.results.append(CheckResult(f"dims: S={s}, A={a}", True, source))
    hook = getattr(cost, "example_context", None)
    contexts: dict[int, Any] = {}

    def context(b):
        """The cost's context, batch (B,): its hook, else what the task's plant observes."""
        if callable(hook):
            return hook(b)
        if task is None or not task.context_keys:
            return None
        if b not in contexts:
            td = task.make_env(b, task.seeds.validation, device).reset()
            contexts[b] = td.select(*task.context_keys)
        return contexts[b]

    def inputs(b, n, h, dtype, seed=0):
        gen = torch.Generator().manual_seed(seed)
        states = 0.5 * torch.randn(b, n, h, s, generator=gen, dtype=torch.float64)
        actions = 0.5 * torch.randn(b, n, h, a, generator=gen, dtype=torch.float64)
        return (
            states.to(device=device, dtype=dtype),
            actions.to(device=device, dtype=dtype),
            context(b),
        )

    for b, n, h, _ in SHAPES:
        for dtype in DTYPES:
            with rec.check(
                f"shape+dtype: running/terminal/total (B={b}, N={n}, H={h}, {_dt(dtype)})"
            ):
                states, actions, ctx = inputs(b, n, h, dtype)
                run = cost.running(states, actions, ctx)
                _tensor(run, "running()", (b, n, h), dtype, device)
                _finite(run, "running()")
                term = cost.terminal(states[:, :, -1], ctx)
                _tensor(term, "terminal()", (b, n), dtype, device)
                _finite(term, "terminal()")
                total = cost.total(states, actions, ctx)
                _tensor(total, "total()", (b, n), dtype, device)
                _expect(
                    torch.allclose(total, run.sum(-1) + term, rtol=1e-5, atol=1e-5),
                    "total() != running().sum(-1) + terminal()",
                )
    with rec.check("determinism: same inputs, same total"):
        states, actions, ctx = inputs(3, 5, 6, torch.float64)
        _same(cost.total(states, actions, ctx), cost.total(states, actions, ctx), "total()")
    with rec.check("purity: total leaves its inputs unchanged"):
        states, actions, ctx = inputs(3, 5, 6, torch.float64)
        s0, a0 = states.clone(), actions.clone()
        cost.total(states, actions, ctx)
        _expect(torch.equal(states, s0), "total() modified the states in place")
        _expect(torch.equal(actions, a0), "total() modified the actions in place")
    with rec.check("batch independence: sample 0 alone costs the same"):
        # Samples are independent candidates (environments may share a context).
        states, actions, ctx = inputs(3, 5, 6, torch.float64)
        _close(
            cost.total(states[:, :1], actions[:, :1], ctx),
            cost.total(states, actions, ctx)[:, :1],
            "total() of sample 0",
        )
    return rec.results


# -- update rules -----------------------------------------------------------------------
def _update_inputs(b, n, h, a, dtype, device, seed=0):
    gen = torch.Generator().manual_seed(seed)
    mean = 0.3 * torch.randn(b, h, a, generator=gen, dtype=torch.float64)
    cov = 0.5 + torch.rand(b, h, a, generator=gen, dtype=torch.float64)
    samples = mean[:, None] + cov.sqrt()[:, None] * torch.randn(
        b, n, h, a, generator=gen, dtype=torch.float64
    )
    costs = samples.pow(2).sum((-1, -2)) + torch.rand(b, n, generator=gen, dtype=torch.float64)
    return [t.to(device=device, dtype=dtype) for t in (mean, cov, costs, samples)]


def check_update(cls: type, params=None, device="cpu") -> list[CheckResult]:
    """Contract of :class:`l2o.updates.base.UpdateRule` subclasses."""
    from l2o.updates.base import UpdateRule

    rec = _Recorder()
    with rec.check("interface: subclasses UpdateRule"):
        _expect(
            isinstance(cls, type) and issubclass(cls, UpdateRule), f"{cls!r} is not an UpdateRule"
        )
    config = _make_config(cls, params, rec)
    if config is None or not rec.results[0].passed:
        return rec.results
    shapes = list(SHAPES)
    if not getattr(cls, "any_num_samples", True):
        # A learned rule is trained for one (N, H, A): only that combination is promised.
        probe = cls(config, 8, 10, 1)
        n0, h0, a0 = probe.num_samples, probe.horizon, probe.action_dim
        shapes = [(1, n0, h0, a0), (3, n0, h0, a0)]
        rec.results.append(CheckResult(f"dims: trained for N={n0}, H={h0}, A={a0}", True))

    def run(rule, inputs, state, raw=False):
        if raw:
            return rule._update(*inputs, state)
        return rule.update(*inputs, state)

    for b, n, h, a in shapes:
        for dtype in DTYPES:
            tag = f"(B={b}, N={n}, H={h}, A={a}, {_dt(dtype)})"
            with rec.check(f"shape+dtype: update {tag}"):
                rule = cls(config, n, h, a)
                inputs = _update_inputs(b, n, h, a, dtype, device)
                state = rule.initial_state(b, device, dtype)
                if state is not None:
                    _expect(
                        tuple(state.batch_size) == (b,),
                        f"initial_state batch size {tuple(state.batch_size)}, expected ({b},)",
                    )
                # The raw rule, not the safe wrapper: update() silently replaces a NaN
                # output by the shifted distribution, which would hide the bug.
                mean, cov, new_state = run(rule, inputs, state, raw=True)
                _tensor(mean, "new mean", (b, h, a), dtype, device)
                _tensor(cov, "new cov", (b, h, a), dtype, device)
                _finite(mean, "new mean")
                _finite(cov, "new cov")
                _expect(bool((cov >= 0).all()), "new cov has negative entries")
                if new_state is not None:
                    _expect(
                        tuple(new_state.batch_size) == (b,),
                        f"returned state batch size {tuple(new_state.batch_size)}, expected ({b},)",
                    )
                result = run(rule, inputs, state)
                _tensor(result.all_nonfinite, "all_nonfinite", (b,), torch.bool, device)
                _expect(not result.all_nonfinite.any(), "all_nonfinite set with finite costs")

    b, n, h, a = shapes[-1]
    # float32, the controller's dtype: a rule that only fails float64 fails only above.
    dtype = torch.float32

    def fresh():
        # Seeded: a learned rule's random initial weights must be the same in both runs.
        torch.manual_seed(0)
        rule = cls(config, n, h, a)
        return rule, rule.initial_state(b, device, dtype)

    with rec.check("determinism: same inputs, same update"):
        outs = []
        for _ in range(2):
            rule, state = fresh()
            torch.manual_seed(1)  # a rule may draw random numbers; under one seed it repeats
            outs.append(run(rule, _update_inputs(b, n, h, a, dtype, device), state))
        _same(outs[0].mean, outs[1].mean, "new mean")
        _same(outs[0].cov, outs[1].cov, "new cov")
    with rec.check("purity: update leaves its inputs unchanged"):
        rule, state = fresh()
        inputs = _update_inputs(b, n, h, a, dtype, device)
        before = [t.clone() for t in inputs]
        run(rule, inputs, state)
        for what, t, t0 in zip(("mean", "cov", "costs", "samples"), inputs, before):
            _expect(torch.equal(t, t0), f"update() modified the {what} in place")
    with rec.check("batch independence: environment 0 alone gets the same update"):
        rule, state = fresh()
        inputs = _update_inputs(b, n, h, a, dtype, device)
        whole = run(rule, inputs, state)
        rule, state = fresh()
        alone = run(rule, [t[:1] for t in inputs], state[:1] if state is not None else None)
        _close(alone.mean, whole.mean[:1], "new mean of env 0")
        _close(alone.cov, whole.cov[:1], "new cov of env 0")
    with rec.check("recurrent: a second update with the returned state stays finite"):
        rule, state = fresh()
        inputs = _update_inputs(b, n, h, a, dtype, device)
        first = run(rule, inputs, state)
        second = run(rule, _update_inputs(b, n, h, a, dtype, device, seed=1), first.state, raw=True)
        _finite(second[0], "second new mean")
        _finite(second[1], "second new cov")

    with rec.check("NaN safety: NaN/inf costs get zero weight"):
        rule, state = fresh()
        mean, cov, costs, samples = _update_inputs(b, n, h, a, dtype, device)
        if n < 2:
            raise _Failed("needs N >= 2")
        bad = costs.clone()
        bad[:, 0] = torch.nan
        bad[:, -1] = torch.inf if n > 2 else torch.nan
        result = run(rule, (mean, cov, bad, samples), state)
        _finite(result.mean, "new mean with NaN costs")
        _finite(result.cov, "new cov with NaN costs")
        _expect(not result.all_nonfinite.any(), "all_nonfinite set though some costs are finite")
        # Zero weight means the bad samples' controls cannot matter: move them far away.
        moved = samples.clone()
        moved[:, 0] += 1e3
        moved[:, -1] -= 1e3
        rule2, state2 = fresh()
        again = run(rule2, (mean, cov, bad, moved), state2)
        _expect(
            torch.allclose(result.mean, again.mean, rtol=1e-5, atol=1e-5),
            "moving the NaN-cost samples changed the new mean (they have non-zero weight)",
        )
    with rec.check("NaN safety: no finite cost keeps the shifted distribution"):
        rule, state = fresh()
        mean, cov, costs, samples = _update_inputs(b, n, h, a, dtype, device)
        result = run(rule, (mean, cov, torch.full_like(costs, torch.nan), samples), state)
        _expect(bool(result.all_nonfinite.all()), "all_nonfinite is not set")
        _expect(torch.equal(result.mean, mean), "the mean changed")
        _expect(torch.equal(result.cov, cov), "the covariance changed")
    with rec.check("TensorDict: forward() writes mean, cov and all_nonfinite"):
        from tensordict import TensorDict

        rule, state = fresh()
        mean, cov, costs, samples = _update_inputs(b, n, h, a, dtype, device)
        td = TensorDict(
            {"shifted_mean": mean, "shifted_cov": cov, "costs": costs, "samples": samples},
            batch_size=[b],
        )
        if state is not None:
            td.set("update_state", state)
        out = rule(td)
        for key in ("mean", "cov", "all_nonfinite"):
            _expect(key in out.keys(), f"forward() did not write {key!r}")
    return rec.results


# -- tasks ------------------------------------------------------------------------------
def check_task(cls: type, params=None, device="cpu") -> list[CheckResult]:
    """Contract of :class:`l2o.tasks.base.Task` subclasses (plant, model, success)."""
    from l2o.costs.base import Cost
    from l2o.dynamics.base import Dynamics
    from l2o.tasks.base import Task

    rec = _Recorder()
    with rec.check("interface: subclasses Task"):
        _expect(isinstance(cls, type) and issubclass(cls, Task), f"{cls!r} is not a Task")
    config = _make_config(cls, params, rec)
    if config is None or not rec.results[0].passed:
        return rec.results
    task = None
    with rec.check("construct: from its config"):
        task = cls(config)
        _expect(isinstance(task.name, str) and task.name, "Task.name is empty")
        _expect(isinstance(task.version, str) and task.version, "Task.version is empty")
        _expect(
            isinstance(task.episode_length, int) and task.episode_length >= 1,
            f"episode_length = {task.episode_length!r}",
        )
        seeds = task.seeds
        _expect(
            len({seeds.test, seeds.validation, seeds.train}) == 3,
            f"test, validation and train seeds must differ, got {seeds}",
        )
    if task is None or not rec.results[-1].passed:
        return rec.results
    dyn = cost = None
    with rec.check("model: make_dynamics() and make_cost()"):
        dyn, cost = task.make_dynamics(), task.make_cost()
        _expect(isinstance(dyn, Dynamics), f"make_dynamics() gave {type(dyn).__name__}")
        _expect(isinstance(cost, Cost), f"make_cost() gave {type(cost).__name__}")
    if dyn is None or not rec.results[-1].passed:
        return rec.results
    seed = task.seeds.validation
    with rec.check("plant: make_env(3) passes torchrl's check_env_specs"):
        from torchrl.envs.utils import check_env_specs

        check_env_specs(task.make_env(3, seed, device))
    with rec.check("plant: reset() state is (B, S) and finite"):
        td = task.make_env(3, seed, device).reset()
        state = td.get(task.state_key)
        _expect(
            tuple(state.shape) == (3, dyn.state_dim),
            f"{task.state_key!r} has shape {_shape(state)}, expected (3, {dyn.state_dim})",
        )
        _finite(state, "initial state")
    with rec.check("determinism: episode k is the same alone or batched"):
        one = task.make_env(1, seed, device).reset().get(task.state_key)
        three = task.make_env(3, seed, device).reset().get(task.state_key)
        again = task.make_env(3, seed, device).reset().get(task.state_key)
        _same(three, again, "initial states of the same seed")
        _same(one[0], three[0], "episode 0 alone vs in a batch of 3")
    with rec.check("closed loop: 5 MPC steps, finite actions, (B,) bool success"):
        _closed_loop(task, device)
    return rec.results


def _closed_loop(task, device) -> None:
    """A tiny MPPI controller on the task's plant for a few steps, recorded like ``l2o eval``."""
    from l2o.controller import MPCConfig, MPCController
    from l2o.samplers.gaussian import GaussianConfig, GaussianSampler
    from l2o.updates.mppi import MPPIConfig, MPPIUpdate

    dyn, cost = task.make_dynamics(), task.make_cost()
    defaults = task.controller_defaults()
    unknown = sorted(set(defaults) - _field_names(MPCConfig))
    _expect(not unknown, f"controller_defaults() has keys the controller lacks: {unknown}")
    mpc = MPCConfig(**{**defaults, "num_samples": 4, "horizon": 5})
    ctrl = MPCController(
        mpc,
        GaussianSampler(GaussianConfig(), 4, 5, dyn.action_dim),
        dyn,
        cost,
        MPPIUpdate(MPPIConfig(), 4, 5, dyn.action_dim),
        task.state_key,
        task.context_keys,
    )
    env = task.make_env(2, task.seeds.validation, device)
    td = env.reset()
    ctrl.reset(td)
    states, actions = [td.get(task.state_key)], []
    for _ in range(5):
        td = ctrl(td)
        action = td.get("action")
        _expect(
            tuple(action.shape) == (2, dyn.action_dim),
            f"action has shape {_shape(action)}, expected (2, {dyn.action_dim})",
        )
        _finite(action, "action")
        actions.append(action)
        mpc_td = td.get("mpc")
        td = env.step(td.select("action", *td.keys() - {"next", "mpc"})).get("next")
        td.set("mpc", mpc_td)
        states.append(td.get(task.state_key))
    from tensordict import TensorDict

    episode = TensorDict(
        {"state": torch.stack(states, 1), "action": torch.stack(actions, 1)}, batch_size=[2]
    )
    ok = task.success(episode)
    _tensor(ok, "success()", (2,), torch.bool, ok.device.type)
    for key, value in task.metrics(episode).items():
        _expect(tuple(value.shape) == (2,), f"metrics()[{key!r}] has shape {_shape(value)}")


def _field_names(cls) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


# -- trainers ---------------------------------------------------------------------------
def check_trainer(cls: type, params=None, device="cpu") -> list[CheckResult]:
    """Contract of :class:`l2o.trainers.base.Trainer` subclasses (interface only: a real
    ``fit`` is an experiment, too long for a check)."""
    from l2o.trainers.base import Trainer

    rec = _Recorder()
    with rec.check("interface: subclasses Trainer and implements fit()"):
        _expect(isinstance(cls, type) and issubclass(cls, Trainer), f"{cls!r} is not a Trainer")
        # Component is not an ABC, so an unimplemented fit() is the base's own.
        _expect(cls.fit is not Trainer.fit, "fit() is not implemented")
    if rec.results[0].passed:
        _make_config(cls, params, rec)
    return rec.results


#: Kind -> contract checker ``f(cls, params=None, device="cpu") -> list[CheckResult]``.
CHECKERS: dict[str, Callable[..., list[CheckResult]]] = {
    "samplers": check_sampler,
    "dynamics": check_dynamics,
    "costs": check_cost,
    "updates": check_update,
    "tasks": check_task,
    "trainers": check_trainer,
}


def check_component(
    kind: str,
    cls: type,
    params: Mapping[str, Any] | None = None,
    device: str | torch.device = "cpu",
) -> list[CheckResult]:
    """Run the contract of ``kind`` on class ``cls`` (not necessarily registered).

    Args:
        kind: a registry kind ("samplers", "dynamics", "costs", "updates", "tasks", "trainers").
        cls: the component class.
        params: its ``Config`` fields (default: the dataclass defaults).
        device: where the inputs live ("cpu", "cuda").
    Returns:
        one :class:`CheckResult` per named check, in order.
    """
    if kind not in CHECKERS:
        raise registry.UnknownPluginError("kinds", kind, sorted(CHECKERS))
    with torch.no_grad():
        return CHECKERS[kind](cls, params, device)


def check_plugin(
    kind: str,
    name: str,
    params: Mapping[str, Any] | None = None,
    device: str | torch.device = "cpu",
) -> list[CheckResult]:
    """Load the plugin registered as ``name`` in ``kind`` and run its contract.

    A plugin that fails to import gives one failed ``import`` result (with the error)
    instead of raising; an unknown name raises :class:`~l2o.registry.UnknownPluginError`.
    """
    try:
        cls = registry.load(kind, name)
    except registry.PluginLoadError as exc:
        return [CheckResult("import", False, str(exc))]
    results = [CheckResult("import", True)]
    return results + check_component(kind, cls, params, device)


def format_results(results: list[CheckResult]) -> str:
    """One line per result: ``PASS  name`` or ``FAIL  name: message``."""
    return "\n".join(str(r) for r in results)
