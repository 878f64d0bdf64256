"""The learned update rule: gate identities, shapes, checkpoints, dimension checks."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from l2o.api import build_controller
from l2o.config import ConfigError, build
from l2o.updates.learned import (
    RELAXED_WTA,
    ChoiceLearnedUpdate,
    LearnedConfig,
    LearnedUpdate,
    NetSpec,
    PlainLearnedUpdate,
    ResidualLearnedUpdate,
    UpdateNet,
    WeightsLearnedUpdate,
    orthogonal_part,
    step_gain,
)
from l2o.updates.mppi import MPPIConfig, MPPIUpdate


def problem(b=3, m=4, h=5, a=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    mean = torch.randn(b, h, a, generator=g)
    cov = torch.rand(b, h, a, generator=g) + 0.5
    costs = 100 + 10 * torch.rand(b, m, generator=g)
    return mean, cov, costs


def forced_net(gate_logit: float, learn_cov: bool = False, h=5, a=2, m=4) -> UpdateNet:
    """A net whose outputs ignore the input: h = bias (denormalised), gate = sigmoid(logit)."""
    net = UpdateNet(NetSpec(h, a, m, hidden=8, dropout=0.0, learn_cov=learn_cov)).eval()
    d = h * a
    last = net.mlp[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
        last.bias[:d] = torch.linspace(-1, 1, d)  # h_mu proposal
        last.bias[d : 2 * d] = gate_logit  # g_mu
        if learn_cov:
            last.bias[2 * d : 3 * d] = 0.5  # h_sigma = exp(0.5 * scale + loc)
            last.bias[3 * d :] = gate_logit
    return net


@pytest.mark.parametrize("learn_cov", [False, True])
def test_gate_zero_keeps_shifted_distribution(learn_cov):
    mean, cov, costs = problem()
    new_mean, new_cov = forced_net(-1e4, learn_cov)(mean, cov, costs)
    torch.testing.assert_close(new_mean, mean)
    torch.testing.assert_close(new_cov, cov)


@pytest.mark.parametrize("learn_cov", [False, True])
def test_gate_one_gives_the_proposal(learn_cov):
    mean, cov, costs = problem()
    net = forced_net(1e4, learn_cov)
    new_mean, new_cov = net(mean, cov, costs)
    h = torch.linspace(-1, 1, 10) * net.mean_scale + net.mean_loc
    torch.testing.assert_close(new_mean, h.reshape(1, 5, 2).expand_as(mean))
    if learn_cov:
        h_sigma = (0.5 * net.logcov_scale + net.logcov_loc).exp()
        torch.testing.assert_close(new_cov, h_sigma.reshape(1, 5, 2).expand_as(cov))
    else:
        torch.testing.assert_close(new_cov, cov)  # covariance learning off: kept fixed


def test_half_gate_interpolates():
    mean, cov, costs = problem()
    net = forced_net(0.0)
    new_mean, _ = net(mean, cov, costs)
    h = (torch.linspace(-1, 1, 10) * net.mean_scale + net.mean_loc).reshape(1, 5, 2)
    torch.testing.assert_close(new_mean, 0.5 * mean + 0.5 * h)


@pytest.mark.parametrize("cls", [LearnedUpdate, PlainLearnedUpdate, WeightsLearnedUpdate])
@pytest.mark.parametrize("b,m,h,a", [(1, 1, 1, 1), (4, 2, 7, 1), (2, 9, 3, 3)])
@pytest.mark.parametrize("learn_cov", [False, True])
def test_shapes_for_any_batch_samples_horizon(cls, b, m, h, a, learn_cov):
    rule = cls(LearnedConfig(hidden=16, learn_cov=learn_cov), m, h, a)
    mean, cov, costs = problem(b, m, h, a)
    out = rule.update(mean, cov, costs, torch.zeros(b, m, h, a))
    assert out.mean.shape == out.cov.shape == (b, h, a)
    assert out.all_nonfinite.shape == (b,)
    td = TensorDict(
        {
            "shifted_mean": mean,
            "shifted_cov": cov,
            "costs": costs,
            "samples": torch.zeros(b, m, h, a),
        },
        batch_size=[b],
    )
    assert rule(td)["mean"].shape == (b, h, a)


@pytest.mark.parametrize("cost_norm", ["dataset", "relative", "minmax"])
@pytest.mark.parametrize("k", [0, 1])
def test_cost_normalisations_and_sequence_inputs(cost_norm, k):
    b, m, h, a = 3, 5, 4, 2
    rule = LearnedUpdate(LearnedConfig(hidden=16, cost_norm=cost_norm, sequence_inputs=k), m, h, a)
    mean, cov, costs = problem(b, m, h, a)
    rule.net.fit_normalizer(mean, cov, costs)
    samples = torch.randn(b, m, h, a)
    out = rule.update(mean, cov, costs, samples)
    assert out.mean.shape == (b, h, a) and torch.isfinite(out.mean).all()
    x = rule.net.inputs(mean, cov, costs, samples[:, -1:] if k else None)
    assert x.shape == (b, rule.net.input_dim)
    if cost_norm == "minmax":  # invariant to an affine change of the cost scale
        y = rule.net.inputs(mean, cov, 2.0 * costs + 0.0, samples[:, -1:] if k else None)
        d = h * a
        torch.testing.assert_close(x[:, 2 * d : 2 * d + m], y[:, 2 * d : 2 * d + m])
    if k:  # the last candidate's sequence is read: changing it changes the update
        other = samples.clone()
        other[:, -1] += 1.0
        assert not torch.equal(rule.update(mean, cov, costs, other).mean, out.mean)


@pytest.mark.parametrize("cls", [LearnedUpdate, ResidualLearnedUpdate])
def test_nonfinite_costs_give_finite_updates(cls):
    rule = cls(LearnedConfig(hidden=16), 4, 5, 2)
    mean, cov, costs = problem()
    costs[0, 1] = float("nan")
    costs[1, :] = float("inf")
    out = rule.update(mean, cov, costs, torch.zeros(3, 4, 5, 2))
    assert torch.isfinite(out.mean).all()
    assert out.all_nonfinite.tolist() == [False, True, False]
    torch.testing.assert_close(out.mean[1], mean[1])


def trained_like(cls=LearnedUpdate, m=4, h=5, a=2) -> LearnedUpdate:
    rule = cls(LearnedConfig(hidden=16), m, h, a)
    mean, cov, costs = problem(64, m, h, a, seed=1)
    rule.net.fit_normalizer(mean, cov, costs)
    with torch.no_grad():  # move away from the near-identity initialisation
        for p in rule.net.parameters():
            p.add_(0.3 * torch.randn_like(p))
    return rule


@pytest.mark.parametrize(
    "cls", [LearnedUpdate, PlainLearnedUpdate, WeightsLearnedUpdate, ResidualLearnedUpdate]
)
def test_checkpoint_round_trip_identical_outputs(tmp_path, cls):
    rule = trained_like(cls)
    path = rule.save(tmp_path / "net.pt")
    loaded = cls(LearnedConfig(checkpoint=str(path)), 4, 5, 2)
    mean, cov, costs = problem(6, seed=3)
    a = rule.update(mean, cov, costs, torch.zeros(6, 4, 5, 2))
    b = loaded.update(mean, cov, costs, torch.zeros(6, 4, 5, 2))
    assert torch.equal(a.mean, b.mean) and torch.equal(a.cov, b.cov)
    for key, value in rule.net.state_dict().items():  # statistics travel too
        assert torch.equal(value, loaded.net.state_dict()[key]), key


def test_checkpoint_loads_through_a_config(tmp_path):
    # Cartpole: A = 1; 4 samples plus the two extra candidates = 6 costs.
    rule = trained_like(m=4, h=10, a=1)
    path = rule.save(tmp_path / "net.pt")
    config = {
        "task": {"name": "cartpole"},
        "controller": {"num_samples": 4, "horizon": 10},
        "update": {"name": "learned", "checkpoint": str(path)},
    }
    ctrl = build_controller(config)
    assert isinstance(ctrl.update_rule, LearnedUpdate)
    assert not ctrl.update_rule.net.training  # dropout off at inference
    td = ctrl.reset(batch_size=2)
    td["state"] = torch.zeros(2, 4)
    assert torch.isfinite(ctrl(td)["action"]).all()


@pytest.mark.parametrize(
    "controller, message",
    [
        ({"num_samples": 3, "horizon": 10}, "num_samples (N) = 4, but the controller has"),
        ({"num_samples": 4, "horizon": 12}, "horizon (H) = 10, but the controller has"),
    ],
)
def test_dimension_mismatch_fails_at_build_time(tmp_path, controller, message):
    path = trained_like(m=4, h=10, a=1).save(tmp_path / "net.pt")
    config = {
        "task": {"name": "cartpole"},
        "controller": controller,
        "update": {"name": "learned", "checkpoint": str(path)},
    }
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        build_controller(config)


def test_action_dim_mismatch_is_named(tmp_path):
    path = trained_like(m=4, h=5, a=2).save(tmp_path / "net.pt")
    with pytest.raises(ConfigError, match=r"action_dim \(A\) = 2"):
        LearnedUpdate(LearnedConfig(checkpoint=str(path)), 4, 5, 1)


def test_wrong_plugin_and_missing_file(tmp_path):
    path = trained_like(PlainLearnedUpdate).save(tmp_path / "plain.pt")
    with pytest.raises(ConfigError, match="learned_plain"):
        LearnedUpdate(LearnedConfig(checkpoint=str(path)), 4, 5, 2)
    with pytest.raises(ConfigError, match="not found"):
        LearnedUpdate(LearnedConfig(checkpoint=str(tmp_path / "nope.pt")), 4, 5, 2)


def test_plain_ablation_has_no_gate_and_weights_ablation_reads_weights():
    plain = PlainLearnedUpdate(LearnedConfig(hidden=8), 4, 5, 2)
    assert plain.net.mlp[-1].out_features == 10  # h only
    gated = LearnedUpdate(LearnedConfig(hidden=8), 4, 5, 2)
    assert gated.net.mlp[-1].out_features == 20  # h and g
    weights = WeightsLearnedUpdate(LearnedConfig(hidden=8, temperature=2.0), 4, 5, 2)
    costs = torch.tensor([[0.0, 2.0, 4.0, float("inf")]])
    feats = weights.net.cost_features(costs)
    torch.testing.assert_close(feats.sum(-1), torch.ones(1))
    assert feats[0, 3] == 0 and feats[0, 0] > feats[0, 1] > feats[0, 2]


def test_residual_starts_as_mppi_and_adds_its_correction():
    """learned_residual before training is M-sample MPPI at its temperature (the reference:
    :class:`MPPIUpdate`), failed samples included; a nonzero last-layer bias then shifts
    the mean by exactly bias * mean_scale."""
    b, m, h, a = 4, 6, 5, 2
    rule = ResidualLearnedUpdate(LearnedConfig(hidden=16, temperature=0.5), m, h, a)
    mppi = MPPIUpdate(MPPIConfig(temperature=0.5), m, h, a)
    mean, cov, costs = problem(b, m, h, a, seed=4)
    costs = costs / 10.0  # spread of ~1: weights neither uniform nor one-hot at T = 0.5
    costs[0, 2] = float("inf")
    samples = torch.randn(b, m, h, a, generator=torch.Generator().manual_seed(5))
    out, ref = rule.update(mean, cov, costs, samples), mppi.update(mean, cov, costs, samples)
    torch.testing.assert_close(out.mean, ref.mean)
    assert torch.equal(out.cov, cov)
    assert not torch.allclose(ref.mean, mean)  # the MPPI step is not the identity here
    with torch.no_grad():
        rule.net.mlp[-1].bias.copy_(torch.linspace(-1, 1, h * a))
        rule.net.mean_scale.fill_(0.5)
    shifted = rule.update(mean, cov, costs, samples).mean
    torch.testing.assert_close(
        shifted - ref.mean, 0.5 * torch.linspace(-1, 1, h * a).view(h, a).expand(b, h, a)
    )


def test_orthogonal_part_closed_forms():
    """orthogonal_part: in 2-D, (3, 4) against (1, 0) is (0, 4); the result is orthogonal
    to the direction and the two parts add back up; a zero direction changes nothing;
    the direction broadcasts over a proposal dimension."""
    torch.testing.assert_close(
        orthogonal_part(torch.tensor([[3.0, 4.0]]), torch.tensor([[2.0, 0.0]])),
        torch.tensor([[0.0, 4.0]]),
    )
    g = torch.Generator().manual_seed(13)
    v, d = torch.randn(6, 10, generator=g), torch.randn(6, 10, generator=g)
    p = orthogonal_part(v, d)
    torch.testing.assert_close((p * d).sum(-1), torch.zeros(6), atol=1e-5, rtol=0)
    along = (v * d).sum(-1, keepdim=True) / d.pow(2).sum(-1, keepdim=True) * d
    torch.testing.assert_close(p + along, v)
    assert torch.equal(orthogonal_part(v, torch.zeros(6, 10)), v)
    three = orthogonal_part(torch.randn(6, 3, 10, generator=g), d[:, None])
    torch.testing.assert_close((three * d[:, None]).sum(-1), torch.zeros(6, 3), atol=1e-5, rtol=0)


@pytest.mark.parametrize("modes", [1, 3])
def test_orthogonal_correction_keeps_all_of_mppis_step(modes):
    """learned_residual with ``correction: orthogonal``: untrained it is MPPI (reference:
    :class:`MPPIUpdate`); with a forced correction its step s = new mean - shifted mean
    satisfies <s, m> = |m|^2 for MPPI's step m (standardised units), so |s| >= |m|; and
    when the correction is the expert's step e itself, its gain is MPPI's plus
    |P e|^2 / |e|^2 >= 0 (P: the part orthogonal to m), the closed form."""
    b, m, h, a = 5, 6, 4, 2
    cfg = LearnedConfig(hidden=16, temperature=0.5, modes=modes, correction="orthogonal")
    rule = ResidualLearnedUpdate(cfg, m, h, a)
    assert rule.net.spec.correction == "orthogonal"
    mean, cov, costs = problem(b, m, h, a, seed=14)
    costs = costs / 10.0
    samples = torch.randn(b, m, h, a, generator=torch.Generator().manual_seed(15))
    ref = MPPIUpdate(MPPIConfig(temperature=0.5), m, h, a).update(mean, cov, costs, samples)
    torch.testing.assert_close(rule.update(mean, cov, costs, samples).mean, ref.mean)
    net, d = rule.net, h * a
    scale = torch.linspace(0.5, 2.0, d)
    with torch.no_grad():
        net.mean_scale.copy_(scale)
        net.mlp[-1].weight.zero_()
        net.mlp[-1].bias.zero_()
        net.mlp[-1].bias[:d] = torch.linspace(-1.0, 1.0, d)  # proposal 1 (scores tie: it acts)
    step = ((rule.update(mean, cov, costs, samples).mean - mean).reshape(b, -1)) / scale
    mppi_step = (ref.mean - mean).reshape(b, -1) / scale
    torch.testing.assert_close((step * mppi_step).sum(-1), mppi_step.pow(2).sum(-1))
    assert (step.norm(dim=-1) >= mppi_step.norm(dim=-1) * (1 - 1e-6)).all()
    assert not torch.allclose(step, mppi_step)  # the sideways part is there
    if modes > 1:
        return
    # The correction equal to the expert's step (one row at a time, through the bias).
    target = mean + torch.randn(b, h, a, generator=torch.Generator().manual_seed(16))
    for row in range(b):
        expert = (target[row] - mean[row]).reshape(-1) / scale
        with torch.no_grad():
            net.mlp[-1].bias.copy_(expert)
        new = rule.update(
            mean[row : row + 1], cov[:1], costs[row : row + 1], samples[row : row + 1]
        )
        m_row = mppi_step[row]
        perp = orthogonal_part(expert, m_row)
        want = (m_row @ expert + perp.pow(2).sum()) / expert.pow(2).sum()
        got = step_gain(new.mean, mean[row : row + 1], target[row : row + 1], scale)
        assert float(got) == pytest.approx(float(want), rel=1e-5)
        assert (
            float(got)
            >= float(
                step_gain(
                    ref.mean[row : row + 1], mean[row : row + 1], target[row : row + 1], scale
                )
            )
            - 1e-6
        )


@pytest.mark.parametrize("decay", [1.0, 0.8, 0.5])
def test_loss_decay_weights_the_horizon_steps(decay):
    """loss_decay d: an error of 1 on every entry of step t alone costs
    d^t (1 - d) / (1 - d^H) (1 / H at d = 1), the closed form of the weights normalised to
    mean 1; an error on every entry costs 1 whatever d; older checkpoints (no stored
    weights) load."""
    h, a = 6, 2
    net = UpdateNet(NetSpec(h, a, 4, hidden=8, loss_decay=decay))
    cov = torch.ones(1, h, a)
    for t in (0, 3):
        target = torch.zeros(1, h, a)
        target[0, t] = 1.0
        want = 1.0 / h if decay == 1.0 else decay**t * (1 - decay) / (1 - decay**h)
        got = net.target_loss(torch.zeros(1, h, a), cov, target, cov)
        assert float(got) == pytest.approx(want, rel=1e-6)
    everywhere = net.target_loss(torch.zeros(1, h, a), cov, torch.ones(1, h, a), cov)
    assert float(everywhere) == pytest.approx(1.0, rel=1e-6)
    assert "loss_weights" not in net.state_dict()


def test_correction_option_is_checked():
    # The value is checked where every Literal field of a config is (l2o.config.build).
    with pytest.raises(
        ConfigError, match="'sideways' is not valid; choose one of 'free', 'orthogonal'"
    ):
        build(LearnedConfig, {"correction": "sideways"}, "update.")
    with pytest.raises(ConfigError, match="loss_decay must be"):
        LearnedConfig(loss_decay=0.0)
    with pytest.raises(ConfigError, match="only learned_residual"):
        LearnedUpdate(LearnedConfig(hidden=8, correction="orthogonal"), 4, 5, 2)


def test_residual_has_no_learned_covariance():
    with pytest.raises(ConfigError, match="learn_cov"):
        ResidualLearnedUpdate(LearnedConfig(hidden=8, learn_cov=True), 4, 5, 2)


def test_choice_starts_at_the_lowest_cost_candidate_and_never_picks_a_failed_one():
    """learned_choice before training returns the lowest-cost candidate, the limit of
    :class:`MPPIUpdate` as its temperature goes to 0 (reference: MPPI at T = 1e-6 on
    costs ~10 apart), and a +inf (failed) candidate even when its score is raised."""
    b, m, h, a = 4, 6, 5, 2
    rule = ChoiceLearnedUpdate(LearnedConfig(hidden=16, temperature=0.01), m, h, a)
    mppi = MPPIUpdate(MPPIConfig(temperature=1e-6), m, h, a)
    mean, cov, costs = problem(b, m, h, a, seed=6)
    costs[1, costs[1].argmin()] = float("inf")
    samples = torch.randn(b, m, h, a, generator=torch.Generator().manual_seed(7))
    out = rule.update(mean, cov, costs, samples)
    torch.testing.assert_close(out.mean, mppi.update(mean, cov, costs, samples).mean)
    assert torch.equal(out.cov, cov)
    with torch.no_grad():  # a huge score for the failed candidate of row 1 alone
        bias = torch.zeros(m)
        bias[costs[1].isinf().nonzero()[0, 0]] = 1e6
        rule.net.mlp[-1].bias.copy_(bias)
    picked = rule.update(mean, cov, costs, samples).mean
    assert torch.isfinite(costs[1][(samples[1] == picked[1]).flatten(1).all(-1)]).all()


def test_choice_targets_are_the_candidates_nearest_the_expert():
    """The training target is the candidate nearest the expert's mean in the loss's
    standardised units (per-entry scales), skipping failed candidates; its cross-entropy
    is log(M) for equal scores."""
    m, h, a = 5, 3, 2
    net = ChoiceLearnedUpdate(LearnedConfig(hidden=8), m, h, a).net
    gen = torch.Generator().manual_seed(8)
    candidates = torch.randn(3, m, h, a, generator=gen)
    target = candidates[:, 2] + 0.01 * torch.randn(3, h, a, generator=gen)
    costs = torch.ones(3, m)
    assert net.choice_targets(costs, candidates, target).tolist() == [2, 2, 2]
    costs[1, 2] = float("inf")
    second = (candidates[1] - target[1]).pow(2).flatten(1).sum(-1)
    second[2] = float("inf")
    assert net.choice_targets(costs, candidates, target)[1] == second.argmin()
    # A scale that shrinks the first entry's differences makes the second entry decide.
    candidates = torch.zeros(1, 2, 1, 2)
    candidates[0, 0, 0] = torch.tensor([0.0, 1.0])
    candidates[0, 1, 0] = torch.tensor([3.0, 0.0])
    target = torch.tensor([[[3.0, 1.0]]])
    wide = ChoiceLearnedUpdate(LearnedConfig(hidden=8), 2, 1, 2).net
    assert wide.choice_targets(torch.ones(1, 2), candidates, target).item() == 1
    wide.mean_scale.copy_(torch.tensor([100.0, 1.0]))
    assert wide.choice_targets(torch.ones(1, 2), candidates, target).item() == 0
    loss = net.choice_loss(torch.zeros(3, m), torch.tensor([0, 1, 4]))
    torch.testing.assert_close(loss, torch.full((3,), math.log(m)))


def test_residual_with_modes_starts_as_mppi_and_trains_winner_takes_all():
    """learned_residual with K = 2 proposals: untrained it is M-sample MPPI (reference:
    :class:`MPPIUpdate`); with forced outputs it acts on the best-scored proposal, and its
    loss is the nearest proposal's squared error + RELAXED_WTA x the other's + the
    scores' cross-entropy against the nearest (closed forms)."""
    b, m, h, a = 3, 6, 2, 1
    rule = ResidualLearnedUpdate(LearnedConfig(hidden=16, temperature=0.5, modes=2), m, h, a)
    mppi = MPPIUpdate(MPPIConfig(temperature=0.5), m, h, a)
    mean, cov, costs = problem(b, m, h, a, seed=9)
    costs = costs / 10.0
    samples = torch.randn(b, m, h, a, generator=torch.Generator().manual_seed(10))
    ref = mppi.update(mean, cov, costs, samples).mean
    torch.testing.assert_close(rule.update(mean, cov, costs, samples).mean, ref)
    net = rule.net
    with torch.no_grad():  # corrections (+1, -2) per entry, scores (0, ln 3): acts on proposal 2
        net.mlp[-1].weight.zero_()
        net.mlp[-1].bias.copy_(torch.tensor([1.0, 1.0, -2.0, -2.0, 0.0, math.log(3.0)]))
    torch.testing.assert_close(rule.update(mean, cov, costs, samples).mean, ref - 2.0)
    target = ref + 0.5  # proposal 1 (ref + 1) is nearer: errors 0.25 and 6.25
    loss = net.row_loss(mean, cov, costs, None, ref, target, cov)
    expected = 0.25 + RELAXED_WTA * 6.25 - math.log(1.0 / 4.0)  # softmax(0, ln 3)[0] = 1/4
    torch.testing.assert_close(loss, torch.full((b,), expected))


def test_modes_need_the_residual_rule():
    with pytest.raises(ConfigError, match="modes"):
        LearnedUpdate(LearnedConfig(hidden=8, modes=3), 4, 5, 2)
    with pytest.raises(ConfigError, match="modes must be"):
        LearnedConfig(modes=0)


def test_step_scale_multiplies_the_step_from_the_shifted_mean():
    """step_scale k acts on shifted mean + k x (the rule's new mean - shifted mean), for
    the gated rule (reference: its own k = 1 output) and for learned_residual (reference:
    :class:`MPPIUpdate`'s step, untrained); the covariance is untouched."""
    b, m, h, a = 3, 6, 4, 2
    mean, cov, costs = problem(b, m, h, a, seed=11)
    costs = costs / 10.0
    samples = torch.randn(b, m, h, a, generator=torch.Generator().manual_seed(12))
    ref = MPPIUpdate(MPPIConfig(temperature=0.5), m, h, a).update(mean, cov, costs, samples)
    torch.manual_seed(0)
    gated = LearnedUpdate(LearnedConfig(hidden=8), m, h, a)
    base = gated.update(mean, cov, costs, samples).mean
    for scale in (0.5, 2.0):
        residual = ResidualLearnedUpdate(
            LearnedConfig(hidden=8, temperature=0.5, step_scale=scale), m, h, a
        )
        out = residual.update(mean, cov, costs, samples)
        torch.testing.assert_close(out.mean, mean + scale * (ref.mean - mean))
        assert torch.equal(out.cov, cov)
        gated.config.step_scale = scale
        torch.testing.assert_close(
            gated.update(mean, cov, costs, samples).mean, mean + scale * (base - mean)
        )
    with pytest.raises(ConfigError, match="step_scale must be"):
        LearnedConfig(step_scale=0.0)


def test_step_gain_identities():
    """step_gain: the expert's own step 1, keeping the mean 0, half the step 0.5, and a
    component orthogonal to every expert step changes nothing; per-entry units apply."""
    g = torch.Generator().manual_seed(3)
    mean, target = torch.randn(5, 4, 2, generator=g), torch.randn(5, 4, 2, generator=g)
    expert = target - mean
    assert float(step_gain(target, mean, target)) == pytest.approx(1.0)
    assert float(step_gain(mean, mean, target)) == 0.0
    assert float(step_gain(mean + 0.5 * expert, mean, target)) == pytest.approx(0.5)
    flat = expert.reshape(5, -1)
    noise = torch.randn(5, 8, generator=g)
    noise -= (noise * flat).sum(-1, keepdim=True) / flat.pow(2).sum(-1, keepdim=True) * flat
    assert float(step_gain(target + noise.view(5, 4, 2), mean, target)) == pytest.approx(1.0)
    scale = torch.tensor([1.0, 2.0] * 4)
    only_first = mean + expert * torch.tensor([1.0, 0.0])  # action 0 of the expert's step
    want = expert[..., 0].pow(2).sum() / (
        expert[..., 0].pow(2).sum() + expert[..., 1].pow(2).sum() / 4
    )
    assert float(step_gain(only_first, mean, target, scale)) == pytest.approx(float(want))


@pytest.mark.parametrize("k", [0, 1])
@pytest.mark.parametrize("cls", [LearnedUpdate, ResidualLearnedUpdate, ChoiceLearnedUpdate])
def test_moving_a_non_finite_cost_candidate_leaves_the_update_bit_identical(cls, k):
    """The last candidate (the one ``sequence_inputs`` = 1 reads) has a NaN cost: where
    it lies must not change the new mean; with a finite cost it does (reference)."""
    b, m, h, a = 3, 5, 4, 2
    torch.manual_seed(0)
    rule = cls(LearnedConfig(hidden=8, sequence_inputs=k, temperature=0.5), m, h, a)
    with torch.no_grad():  # an output that depends on every input
        rule.net.mlp[-1].weight.normal_()
    mean, cov, costs = problem(b, m, h, a)
    samples = torch.randn(b, m, h, a, generator=torch.Generator().manual_seed(1))
    moved = samples.clone()
    moved[:, -1] += 3.0
    nan_costs = costs.clone()
    nan_costs[:, -1] = torch.nan
    with torch.no_grad():
        base = rule.update(mean, cov, nan_costs, samples).mean
        assert torch.isfinite(base).all()
        assert torch.equal(rule.update(mean, cov, nan_costs, moved).mean, base)
        if k or cls is ResidualLearnedUpdate:  # a finite candidate that is read moves it
            low = costs.clone()
            low[:, -1] = costs.min() - 5.0  # the best: the residual's and choice's pick too
            reference = rule.update(mean, cov, low, samples).mean
            assert not torch.equal(rule.update(mean, cov, low, moved).mean, reference)


def test_a_rules_spec_is_derived_from_its_config_and_head():
    cfg = LearnedConfig(hidden=16, dropout=0.0, cost_norm="minmax", modes=2, loss_decay=0.9)
    spec = ResidualLearnedUpdate(cfg, 4, 5, 2).net.spec
    assert (spec.hidden, spec.dropout, spec.cost_norm, spec.modes, spec.loss_decay) == (
        16,
        0.0,
        "minmax",
        2,
        0.9,
    )
    assert (spec.gated, spec.cost_input, spec.prior, spec.head) == (
        False,
        "weights",
        "mppi",
        "residual",
    )
    assert spec.sequence_inputs == 0  # None outside a trainer


@pytest.mark.parametrize(
    "cls", [LearnedUpdate, PlainLearnedUpdate, WeightsLearnedUpdate, ResidualLearnedUpdate]
)
def test_a_spec_without_a_head_name_builds_the_same_head(cls):
    """Checkpoints written before heads had names carry no ``head``: UpdateNet(spec)
    maps their fields to the head the rule builds, with the same state dict keys."""
    net = cls(LearnedConfig(hidden=8), 4, 5, 2).net
    old = NetSpec(**{**net.spec.__dict__, "head": ""})
    rebuilt = UpdateNet(old)
    assert type(rebuilt) is type(net)
    assert list(rebuilt.state_dict()) == list(net.state_dict())


def test_bfloat16_layers_only_at_inference():
    """matmul_dtype bfloat16: under no_grad the new mean is the float32 one to bfloat16's
    precision (not bit for bit), in the inputs' dtype; with gradients (training) the
    float32 result exactly; a bad value is a one-line ConfigError naming the choices."""
    b, m, h, a = 4, 6, 5, 2
    mean, cov, costs = problem(b, m, h, a, seed=21)
    samples = torch.randn(b, m, h, a, generator=torch.Generator().manual_seed(22))
    torch.manual_seed(0)
    rule = LearnedUpdate(LearnedConfig(hidden=64, dropout=0.0), m, h, a)
    rule.eval()
    with torch.no_grad():
        exact = rule.update(mean, cov, costs, samples).mean
        rule.config.matmul_dtype = "bfloat16"
        low = rule.update(mean, cov, costs, samples).mean
    assert low.dtype == exact.dtype == torch.float32
    assert not torch.equal(low, exact)
    scale = (exact - mean).abs().max()
    assert (low - exact).abs().max() <= 0.05 * scale  # bfloat16: 8 bits of mantissa
    assert torch.equal(rule.update(mean, cov, costs, samples).mean, exact)  # grad enabled
    with pytest.raises(ConfigError, match="matmul_dtype.*float32.*bfloat16"):
        build(LearnedConfig, {"matmul_dtype": "int8"})


def test_bfloat16_layers_are_cast_once_and_again_after_the_weights_change():
    """The bfloat16 copy of the layers gives autocast's floats bit for bit, is reused while
    the weights stay, and is made again once a weight changes in place (a training step)."""
    b, m, h, a = 5, 6, 5, 2
    mean, cov, costs = problem(b, m, h, a, seed=23)
    samples = torch.randn(b, m, h, a, generator=torch.Generator().manual_seed(24))
    torch.manual_seed(1)
    rule = LearnedUpdate(LearnedConfig(hidden=64, dropout=0.0, matmul_dtype="bfloat16"), m, h, a)
    rule.eval()

    def autocast_mean():
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return rule.net.from_candidates(mean, cov, costs, samples)[0].float()

    with torch.no_grad():
        first = rule.update(mean, cov, costs, samples).mean
        assert torch.equal(first, autocast_mean())
        cast = rule.net._cast_mlp[1]
        assert torch.equal(rule.update(mean, cov, costs, samples).mean, first)
        assert rule.net._cast_mlp[1] is cast  # reused
        rule.net.mlp[-1].bias.add_(0.5)
        moved = rule.update(mean, cov, costs, samples).mean
        assert rule.net._cast_mlp[1] is not cast
        assert not torch.equal(moved, first)
        assert torch.equal(moved, autocast_mean())
    assert rule.net.mlp[0].weight.dtype == torch.float32  # the float32 layers are back
