"""The numba closed loop and its adjoint: values, gradients, and where they are wired."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from frarl.car_following.envs import adjoint  # noqa: E402
from frarl.car_following.envs.closed_loop import default_search_space  # noqa: E402
from frarl.car_following.envs.differentiable import DifferentiableClosedLoop, closed_loop  # noqa: E402
from frarl.car_following.envs.dynamics import SIGNAL_NAMES, CarFollowingParams  # noqa: E402
from frarl.car_following.training.envs import closed_loop_system, spec_for  # noqa: E402
from frarl.training.post import load_run_policy  # noqa: E402
from mtlfalsify.errors import ConfigError  # noqa: E402
from mtlfalsify.falsify import falsify  # noqa: E402
from mtlfalsify.torch import TorchMonitor  # noqa: E402
from mtlfalsify.torch.space import decode  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "results" / "study" / "runs" / "ba_ppo" / "seed_0"
WORLDS = {mode: CarFollowingParams(max_steps=150, standstill=mode) for mode in ("reverse", "hold")}


@pytest.fixture(scope="module")
def committed():
    """The committed BA PPO policy, its config and a 150-step search space."""
    cfg, model = load_run_policy(COMMITTED)
    return cfg, model, default_search_space(cfg.system, control_points=6, params=WORLDS["hold"])


def _autograd_trace(system, x0, inputs, times):
    """The torch-operation closed loop (the reference the adjoint must equal)."""
    commands = torch.clamp(inputs["a_lead"], *system.params.lead_accel_bounds)
    state = system._initial_state(x0, commands)
    return system.simulate_autograd(state, commands, np.asarray(times))


def test_committed_policy_is_read_and_simulated_like_the_rollout(committed):
    cfg, model, space = committed
    for params in WORLDS.values():
        system = closed_loop_system(model, cfg.system, params)
        assert isinstance(system, DifferentiableClosedLoop)
        assert system.mlp is not None
        assert list(system.mlp.widths) == [5, 64, 64, 1]
        points = np.random.default_rng(0).random((32, space.dim))
        expected = system.simulate(*space.decode(points), space.times)
        actual = system.simulate_torch(*decode(space, torch.tensor(points)), space.times)
        for name in SIGNAL_NAMES:  # float tolerance: the float32 GEMM's summation order
            np.testing.assert_allclose(actual[name], expected[name], rtol=0, atol=1e-4)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10**6), mode=st.sampled_from(sorted(WORLDS)))
def test_adjoint_gradient_equals_autograd(committed, seed, mode):
    cfg, model, space = committed
    system = closed_loop_system(model, cfg.system, WORLDS[mode])
    monitor = TorchMonitor(spec_for(cfg).formula)
    points = np.random.default_rng(seed).random((4, space.dim))

    def gradient(simulate):
        x = torch.tensor(points, requires_grad=True)
        x0, inputs = decode(space, x)
        rho = monitor.robustness(simulate(system, x0, inputs, space.times))
        rho.sum().backward()
        return rho.detach().numpy(), x.grad.numpy()

    rho, fast = gradient(type(system).simulate_torch)
    rho_ref, slow = gradient(_autograd_trace)
    np.testing.assert_allclose(rho, rho_ref, rtol=0, atol=1e-4)
    # autograd differentiates the float32 policy in float32; the adjoint in float64
    np.testing.assert_allclose(fast, slow, rtol=1e-4, atol=1e-4 * np.abs(slow).max())


def _stopping_case(mode, seed):
    """A random tanh actor (torch and read), and a batch in which leaders (and egos) stop."""
    from types import SimpleNamespace

    torch.manual_seed(seed)
    trunk = torch.nn.Sequential(
        torch.nn.Linear(5, 16), torch.nn.Tanh(), torch.nn.Linear(16, 16), torch.nn.Tanh()
    )
    head = torch.nn.Linear(16, 1)
    with torch.no_grad():
        head.bias.fill_(-0.5)  # brakes more often than not, so held egos stop in "hold"
    mlp = adjoint.read_mlp(SimpleNamespace(trunk=trunk), torch.nn.Sequential(), head, -1.0, 1.0)
    actor = torch.nn.Sequential(trunk, head).requires_grad_(False)
    rng = np.random.default_rng(seed)
    b, t = 6, 80
    inputs = (
        10.0 + rng.uniform(3.0, 20.0, b),  # s_lead0
        rng.uniform(0.5, 4.0, b),  # v_lead0
        rng.uniform(0.5, 4.0, b),  # v_ego0
        rng.uniform(-6.0, 1.0, (b, t)),  # commands
    )
    return mlp, actor, WORLDS[mode], inputs


@pytest.mark.parametrize("mode", sorted(WORLDS))
def test_adjoint_matches_autograd_and_finite_differences_through_stops(mode):
    mlp, actor, params, inputs = _stopping_case(mode, 3)
    out, ends = adjoint.simulate(mlp, params, *inputs)
    assert (out[adjoint.V_LEAD, :, -1] == 0).any()  # the leader's stop branch is exercised
    if mode == "hold":
        assert (out[adjoint.V_EGO] == 0).any()  # and the held ego's
    rng = np.random.default_rng(1)
    weight = rng.normal(size=out.shape)
    analytic = adjoint.adjoint(mlp, params, out, ends, inputs[3], weight)
    # autograd through the torch-operation closed loop with the same actor
    system = DifferentiableClosedLoop("ba", lambda obs: torch.clamp(actor(obs), -1, 1), params)
    tensors = [torch.tensor(x, requires_grad=True) for x in inputs]
    s_lead0, v_lead0, v_ego0, commands = tensors
    zero = torch.zeros_like(v_lead0)
    state = {"s_ego": zero + params.ego_start, "v_ego": v_ego0, "a_ego": zero}
    state.update(s_lead=s_lead0, v_lead=v_lead0, a_lead=zero)
    trace = system.simulate_autograd(state, commands, np.arange(commands.shape[1]) * params.dt)
    stacked = torch.stack([trace[name] for name in SIGNAL_NAMES])
    np.testing.assert_allclose(stacked.detach().numpy(), out, rtol=0, atol=1e-4)
    (stacked * torch.tensor(weight)).sum().backward()
    for ours, tensor in zip(analytic, tensors, strict=True):
        reference = tensor.grad.numpy()
        np.testing.assert_allclose(ours, reference, rtol=1e-3, atol=1e-4 * np.abs(reference).max())
    # central differences along random directions (float32 observations: steps of 1e-4)
    eps = 1e-4
    for _ in range(3):
        direction = [rng.normal(size=np.shape(x)) for x in inputs]
        up = [x + eps * d for x, d in zip(inputs, direction, strict=True)]
        down = [x - eps * d for x, d in zip(inputs, direction, strict=True)]
        numeric = (
            np.sum(weight * adjoint.simulate(mlp, params, *up)[0])
            - np.sum(weight * adjoint.simulate(mlp, params, *down)[0])
        ) / (2 * eps)
        exact = sum(np.sum(g * d) for g, d in zip(analytic, direction, strict=True))
        assert exact == pytest.approx(numeric, rel=2e-2)


def test_read_mlp_reads_sb3_default_networks_and_refuses_others():
    stable_baselines3 = pytest.importorskip("stable_baselines3")
    from frarl.car_following.envs.car_following import CarFollowingEnv
    from frarl.policy import deterministic_policy

    model = stable_baselines3.PPO("MlpPolicy", CarFollowingEnv(system="ba"), seed=0, device="cpu")
    system = closed_loop_system(model, "ba", WORLDS["reverse"])
    assert system.mlp is not None
    assert list(system.mlp.activations) == [1, 1, 0]
    obs = np.random.default_rng(0).normal(size=(64, 5)).astype(np.float32)
    hidden = np.zeros((4, 64), dtype=np.float32)
    mlp = system.mlp
    ours = [
        adjoint._policy(o, mlp.weights, mlp.biases, mlp.widths, mlp.activations, -1.0, 1.0, hidden)
        for o in obs
    ]
    theirs = deterministic_policy(model)(obs)[:, 0]
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-6)  # a few float32 ulps
    p = model.policy
    net = torch.nn.Sequential(*p.mlp_extractor.policy_net, torch.nn.Sigmoid())  # no adjoint
    assert adjoint.read_mlp(p.pi_features_extractor, net, p.action_net, -1.0, 1.0) is None
    plain = closed_loop("ba", lambda o: np.zeros((len(o), 1), np.float32), WORLDS["reverse"])
    assert not isinstance(plain, DifferentiableClosedLoop)  # a policy without its actor-critic


def test_gradient_falsifier_runs_on_the_adjoint_through_the_vec_env(committed):
    """FRARL's callback falsifies the VecEnv's closed loop: it must be the differentiable one."""
    from frarl.car_following.envs.vec_env import CarFollowingVecEnv
    from frarl.policy import deterministic_policy

    cfg, model, space = committed
    env = CarFollowingVecEnv(2, cfg.system, seed=0, params=WORLDS["hold"])
    system = env.closed_loop_system(deterministic_policy(model))
    assert isinstance(system, DifferentiableClosedLoop)
    assert system.mlp is not None
    a = falsify(system, spec_for(cfg), space, method="gradient", budget=6, seed=4)
    b = falsify(system, spec_for(cfg), space, method="gradient", budget=6, seed=4)
    assert a.simulations == 6
    assert a.robustness == b.robustness


def test_a_training_round_uses_the_configs_gradient_options(committed):
    """``falsification: {method: gradient, options: ...}`` reaches the round's falsifier."""
    from frarl.car_following.training.falsification import falsify_policy
    from frarl.training.config import config_from_dict, config_to_dict
    from frarl.training.falsification import callback_options

    cfg, model, _ = committed
    data = config_to_dict(cfg)
    data["falsification"].update(
        method="gradient", budget=3, max_runs=1, options={"learning_rate": 1.0}
    )
    gradient_cfg = config_from_dict(data)
    assert callback_options(gradient_cfg, None)["options"] == {"learning_rate": 1.0}
    _, cost = falsify_policy(model, gradient_cfg, n_scenarios=1, seed=0)
    assert 1 <= cost["simulations"] <= 3  # the gradient ran (its budget), not cross-entropy
    data["falsification"]["options"] = {"learning_rat": 1.0}
    with pytest.raises(ConfigError, match="learning_rat"):
        falsify_policy(model, config_from_dict(data), n_scenarios=1, seed=0)
