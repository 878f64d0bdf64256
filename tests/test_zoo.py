"""The update-rule zoo against closed forms, hand-computed cases and pytorch_mppi."""

from __future__ import annotations

import math

import pytest
import torch

from l2o.updates.covo import CoVOUpdate, covo_covariance, fit_curvature
from l2o.updates.dial import DIALUpdate
from l2o.updates.mppi import MPPIUpdate
from l2o.updates.mppi_cov import MPPICovUpdate
from l2o.updates.predictive_sampling import PredictiveSamplingUpdate
from l2o.updates.smooth_mppi import SmoothMPPIUpdate
from l2o.updates.stein import SteinUpdate, median_bandwidth, svgd_direction

D = torch.float64


def _inputs(b=2, n=5, h=3, a=1, seed=0):
    gen = torch.Generator().manual_seed(seed)
    mean = torch.randn(b, h, a, generator=gen, dtype=D)
    cov = 0.5 + torch.rand(b, h, a, generator=gen, dtype=D)
    samples = mean[:, None] + cov.sqrt()[:, None] * torch.randn(b, n, h, a, generator=gen, dtype=D)
    costs = torch.rand(b, n, generator=gen, dtype=D) * 10
    return mean, cov, costs, samples


# -- predictive sampling ------------------------------------------------------------------
def test_predictive_sampling_keeps_the_cheapest_candidate():
    mean, cov, _, samples = _inputs(b=1, n=3)
    rule = PredictiveSamplingUpdate(PredictiveSamplingUpdate.Config(), 3, 3, 1)
    out = rule.update(mean, cov, torch.tensor([[3.0, 1.0, 2.0]], dtype=D), samples)
    assert torch.equal(out.mean, samples[:, 1]) and torch.equal(out.cov, cov)
    # NaN costs never win.
    out = rule.update(mean, cov, torch.tensor([[float("nan"), 5.0, 2.0]], dtype=D), samples)
    assert torch.equal(out.mean, samples[:, 2])


def test_predictive_sampling_compares_against_the_nominal_only_when_it_is_a_candidate():
    from l2o.api import build_controller

    overrides = {"task": {"name": "cartpole"}, "update": {"name": "predictive_sampling"}}
    for include_mean in (True, False):
        ctrl = build_controller(
            {
                **overrides,
                "controller": {
                    "num_samples": 4,
                    "horizon": 10,
                    "include_mean": include_mean,
                    "record_samples": True,
                },
            }
        )
        td = ctrl.reset(batch_size=2)
        td["state"] = torch.tensor([[0.0, 0.0, math.pi, 0.0], [0.3, 0.0, 2.0, 0.1]])
        mean0 = td["mpc", "mean"].clone()
        td = ctrl(td)
        costs, samples = td["mpc", "costs"], td["mpc", "samples"]
        assert costs.shape[1] == 4 + include_mean
        if include_mean:
            assert torch.equal(samples[:, -1], mean0)  # the nominal is the last candidate
        best = samples[torch.arange(2), costs.argmin(-1)]
        assert torch.equal(td["mpc", "plan"], best)


# -- MPPI with covariance adaptation -------------------------------------------------------
def test_mppi_cov_matches_the_hand_computed_two_sample_case():
    mean = torch.zeros(1, 1, 1, dtype=D)
    cov = torch.ones(1, 1, 1, dtype=D)
    samples = torch.tensor([1.0, -1.0], dtype=D).reshape(1, 2, 1, 1)
    costs = torch.tensor([[0.0, math.log(3.0)]], dtype=D)  # lambda = 1: w = (3/4, 1/4)
    for centre, c in (("new", 0.5), ("shifted", 0.0)):
        cfg = MPPICovUpdate.Config(temperature=1.0, cov_step_size=0.5, centre=centre)
        out = MPPICovUpdate(cfg, 2, 1, 1).update(mean, cov, costs, samples)
        assert out.mean.item() == pytest.approx(0.5)
        spread = 0.75 * (1 - c) ** 2 + 0.25 * (-1 - c) ** 2
        assert out.cov.item() == pytest.approx(0.5 * 1.0 + 0.5 * spread)


def test_mppi_cov_with_shifted_centre_is_mppi_cov_adaptation():
    mean, cov, costs, samples = _inputs()
    ours = MPPICovUpdate(
        MPPICovUpdate.Config(temperature=0.5, cov_step_size=0.3, centre="shifted"), 5, 3, 1
    ).update(mean, cov, costs, samples)
    ref = MPPIUpdate(MPPIUpdate.Config(temperature=0.5, cov_step_size=0.3), 5, 3, 1).update(
        mean, cov, costs, samples
    )
    torch.testing.assert_close(ours.mean, ref.mean)
    torch.testing.assert_close(ours.cov, ref.cov)


# -- CoVO-MPC -------------------------------------------------------------------------------
def test_covo_covariance_hand_computed():
    # d = (1, 4, 16), unit budget: Sigma* ~ d^{-1/2} = (1, 1/2, 1/4), det 1 -> scale 2.
    d = torch.tensor([1.0, 4.0, 16.0], dtype=D).reshape(1, 3, 1)
    out = covo_covariance(d, torch.ones_like(d))
    torch.testing.assert_close(out, torch.tensor([2.0, 1.0, 0.5], dtype=D).reshape(1, 3, 1))


def test_covo_recovers_the_optimal_covariance_of_a_quadratic():
    gen = torch.Generator().manual_seed(3)
    b, n, h, a = 2, 300, 3, 2
    d_true = torch.tensor([[1.0, 9.0], [4.0, 0.25], [2.0, 1.0]], dtype=D).expand(b, h, a)
    optimum = torch.randn(b, h, a, generator=gen, dtype=D)
    mean = torch.zeros(b, h, a, dtype=D)
    cov = torch.full((b, h, a), 0.8, dtype=D)
    samples = mean[:, None] + cov.sqrt()[:, None] * torch.randn(b, n, h, a, generator=gen, dtype=D)
    costs = 0.5 * (d_true[:, None] * (samples - optimum[:, None]) ** 2).sum((-1, -2)) + 7.0
    d_fit = fit_curvature(mean, cov, costs, samples, ridge=1e-9)
    torch.testing.assert_close(d_fit, d_true, rtol=1e-6, atol=1e-6)
    cfg = CoVOUpdate.Config(temperature=1.0, min_curvature=1e-3, ridge=1e-9)
    out = CoVOUpdate(cfg, n, h, a).update(mean, cov, costs, samples)
    # Sigma*_{h,a} = c_a d_{h,a}^{-1/2} with prod_h Sigma*_{h,a} = 0.8^H.
    shape = d_true.rsqrt()
    scale = 0.8 / shape.log().mean(1, keepdim=True).exp()
    torch.testing.assert_close(out.cov, scale * shape, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(out.cov.log().sum(1), torch.full((b, a), 3 * math.log(0.8), dtype=D))


# -- DIAL-MPC -------------------------------------------------------------------------------
def test_dial_schedule_over_horizon_and_control_steps():
    h, n = 4, 3
    cfg = DIALUpdate.Config(beta_iteration=0.5, beta_horizon=2.0, iterations=3)
    rule = DIALUpdate(cfg, n, h, 1)
    mean, _, costs, samples = _inputs(b=1, n=n, h=h)
    cov0 = torch.full((1, h, 1), 4.0, dtype=D)
    state = rule.initial_state(1, "cpu", D)
    cov = cov0
    for k in range(5):
        out = rule.update(mean, cov, costs, samples, state)
        i = min(k + 1, 2)  # the output is the next step's: i = k + 1, capped at N_i - 1
        expect = [4.0 * math.exp(-2 * (i / (0.5 * 3) + (h - 1 - j) / (2.0 * h))) for j in range(h)]
        torch.testing.assert_close(out.cov[0, :, 0], torch.tensor(expect, dtype=D))
        state, cov = out.state, out.cov  # what it is given later does not move sigma_0
    ref = MPPIUpdate(MPPIUpdate.Config(normalize_costs="std"), n, h, 1).update(
        mean, cov0, costs, samples
    )
    torch.testing.assert_close(out.mean, ref.mean)


# -- Stein variational MPC -----------------------------------------------------------------
def test_svgd_direction_two_particles_by_hand():
    x = torch.tensor([[[0.0], [1.0]]], dtype=D)  # (B=1, N=2, D=1)
    s = torch.tensor([[[0.7], [-0.4]]], dtype=D)
    mask = torch.ones(1, 2, dtype=torch.bool)
    # One pair at squared distance 1: h = 1 / log 3, k(x_0, x_1) = exp(-log 3) = 1/3.
    h = median_bandwidth((x - x.transpose(1, 2)) ** 2, mask)
    assert h.item() == pytest.approx(1 / math.log(3))
    phi = svgd_direction(x, s, mask)[0, :, 0]
    push = 2 * math.log(3) / 3  # |grad_{x_i} k(x_i, x_j)| = 2 |x_i - x_j| / h k
    assert phi[0].item() == pytest.approx(0.5 * (0.7 - 0.4 / 3 - push))
    assert phi[1].item() == pytest.approx(0.5 * (-0.4 + 0.7 / 3 + push))


def test_svgd_direction_ignores_dead_particles():
    x = torch.tensor([[[0.0], [1.0], [50.0]]], dtype=D)
    s = torch.tensor([[[0.7], [-0.4], [9.0]]], dtype=D)
    live = torch.tensor([[True, True, False]])
    full = svgd_direction(x[:, :2], s[:, :2], torch.ones(1, 2, dtype=torch.bool))
    torch.testing.assert_close(svgd_direction(x, s, live)[:, :2], full)


def test_stein_without_a_step_is_mppi():
    mean, cov, costs, samples = _inputs()
    cfg = SteinUpdate.Config(temperature=0.5, stein_step_size=0.0)
    ours = SteinUpdate(cfg, 5, 3, 1).update(mean, cov, costs, samples)
    ref = MPPIUpdate(MPPIUpdate.Config(temperature=0.5), 5, 3, 1).update(mean, cov, costs, samples)
    torch.testing.assert_close(ours.mean, ref.mean)


# -- smooth MPPI -----------------------------------------------------------------------------
def test_smooth_mppi_first_step_matches_pytorch_mppi():
    pytorch_mppi = pytest.importorskip("pytorch_mppi")
    k, t, dt, lam, w = 16, 6, 0.5, 0.7, 0.3
    target = torch.linspace(-1.0, 1.0, t, dtype=D)

    def dynamics(state, action, step):  # (K, 2): [position, step counter]
        return torch.stack([state[:, 0] + action[:, 0], state[:, 1] + 1], -1)

    def running_cost(state, action, step):
        return (state[:, 0] - target[step]) ** 2

    torch.manual_seed(0)
    ref = pytorch_mppi.SMPPI(
        dynamics,
        running_cost,
        2,
        noise_sigma=torch.eye(1, dtype=D) * 0.4,
        num_samples=k,
        horizon=t,
        lambda_=lam,
        step_dependent_dynamics=True,
        w_action_seq_cost=w,
        delta_t=dt,
    )
    ref.command(torch.zeros(2, dtype=D))
    actions = ref.perturbed_action.to(D)  # (K, T, 1), the samples SMPPI costed
    positions = actions[..., 0].cumsum(-1)
    costs = ((positions - target) ** 2).sum(-1)[None]  # the rollout costs alone
    rule = SmoothMPPIUpdate(
        SmoothMPPIUpdate.Config(temperature=lam, smoothness_weight=w, delta_t=dt), k, t, 1
    )
    out = rule.update(
        torch.zeros(1, t, 1, dtype=D),
        torch.full((1, t, 1), 0.4 * dt**2, dtype=D),
        costs,
        actions[None],
        rule.initial_state(1, "cpu", D),
    )
    torch.testing.assert_close(out.mean[0], ref.action_sequence.to(D))
    shifted = torch.roll(ref.U.to(D), -1, 0)
    shifted[-1] = 0.0
    torch.testing.assert_close(out.state["velocity"][0], shifted)


# -- l2o bench rules -------------------------------------------------------------------------
def _wilson(k, n, z=1.959963984540054):
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return 100 * (centre - half), 100 * (centre + half)


def test_bench_rules_writes_cells_resumes_and_tabulates(tmp_path):
    import json

    from l2o.cli import main

    out = tmp_path / "bench"
    args = ["bench", "rules", "cartpole", "--rules", "predictive_sampling,mppi"]
    args += ["--samples", "2", "--episodes", "2", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    cell = out / "predictive_sampling" / "N2" / "eval.json"
    data = json.loads(cell.read_text())
    first_outcomes = data["rows"][0]["success_per_episode"]
    assert data["split"] == "test" and data["rows"][0]["episodes"] == 2
    assert data["update"] == {"name": "predictive_sampling"}
    mppi = json.loads((out / "mppi" / "N2" / "eval.json").read_text())
    assert mppi["update"]["normalize_costs"] == "minmax"  # kept from the shared config
    # A cell whose eval.json exists is read, not rerun: a doctored count shows in the table.
    data["rows"][0].update(successes=1, success_rate=0.5)
    cell.write_text(json.dumps(data))
    assert main(args) == 0
    table = (out / "rules.md").read_text()
    low, high = _wilson(1, 2)
    assert f"| predictive_sampling | 50.0 [{low:.1f}, {high:.1f}]," in table
    assert (out / "rules_success_vs_samples.png").is_file()
    assert (out / "rules_success_vs_time.png").is_file()
    # A cell run with other parameters than the current ones is stale: it reruns.
    data["update"] = {"name": "predictive_sampling", "bogus": 1}
    cell.write_text(json.dumps(data))
    assert main(args) == 0
    rerun = json.loads(cell.read_text())
    assert rerun["update"] == {"name": "predictive_sampling"}
    assert rerun["rows"][0]["success_per_episode"] == first_outcomes


def test_bench_rules_runs_a_learned_rule_only_at_its_trained_counts(tmp_path):
    import json

    import yaml

    from l2o.cli import main

    run = tmp_path / "my_run"
    run.mkdir()
    # An untrained network (no checkpoint) stands in for a trained one; it runs with the
    # controller it was trained with, over the task's.
    entry = {"controller": {"noise_std": 1.0}, "update": {"name": "learned", "hidden": 8}}
    (run / "learned.yaml").write_text(yaml.safe_dump({"samples": {2: {"config": entry}}}))
    out = tmp_path / "bench"
    args = ["bench", "rules", "cartpole", "--rules", "mppi", "--learned", str(run / "learned.yaml")]
    assert (
        main([*args, "--samples", "4,2", "--episodes", "1", "--out", str(out), "--no-progress"])
        == 0
    )
    assert sorted(p.name for p in (out / "learned-my_run").iterdir()) == ["N2"]
    assert sorted(p.name for p in (out / "mppi").iterdir()) == ["N2", "N4"]
    assert "| learned-my_run | - |" in (out / "rules.md").read_text()
    cell = json.loads((out / "learned-my_run" / "N2" / "eval.json").read_text())
    assert cell["controller"]["noise_std"] == 1.0
    assert cell["controller"]["horizon"] == 30  # the rest is the task's
    assert json.loads((out / "mppi" / "N2" / "eval.json").read_text())["controller"][
        "noise_std"
    ] == pytest.approx(5.0)


def test_rules_docs_tables_are_the_committed_bench_tables():
    """Every success table of docs/rules.md is marked by the bench's rules.md it copies,
    and that table is what the bench prints from the committed rules.json."""
    import json
    import re
    from pathlib import Path

    from l2o.bench.rules import rules_table

    root = Path(__file__).resolve().parents[1]
    lines = (root / "docs" / "rules.md").read_text().splitlines()
    marked = 0
    for i, line in enumerate(lines):
        if not line.startswith("| rule |"):
            continue
        mark = re.fullmatch(r"<!-- (results/rules/[a-z_]+)/rules.md -->", lines[i - 1])
        assert mark, f"docs/rules.md line {i + 1}: table without a results marker"
        folder = root / mark.group(1)
        j = i
        while j < len(lines) and lines[j].startswith("|"):
            j += 1
        expected = rules_table(json.loads((folder / "rules.json").read_text()))
        assert lines[i:j] == expected.splitlines(), folder
        assert (folder / "rules.md").read_text().startswith(expected + "\n"), folder
        marked += 1
    assert marked >= 2
