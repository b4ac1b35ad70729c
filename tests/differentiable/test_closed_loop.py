"""The differentiable car-following closed loop equals the numpy simulator; its gradients."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")

from frarl.car_following.envs.closed_loop import default_search_space  # noqa: E402
from frarl.car_following.envs.differentiable import DifferentiableClosedLoop  # noqa: E402
from frarl.car_following.envs.dynamics import SIGNAL_NAMES, CarFollowingParams  # noqa: E402
from mtlfalsify import parse  # noqa: E402
from mtlfalsify.falsify import falsify  # noqa: E402
from mtlfalsify.torch import TorchMonitor  # noqa: E402
from mtlfalsify.torch.space import decode  # noqa: E402

SAFETY = parse("G (gap > 0 & v_ego >= 0)")


def linear_actor(weights):
    """A row-wise policy (no matmul, so batch size never changes its rounding)."""
    w = torch.tensor(weights, dtype=torch.float32)

    def actor(obs):
        total = obs[:, 0] * w[0]
        for j in range(1, 5):
            total = total + obs[:, j] * w[j]
        return torch.tanh(total + w[5])[:, None]

    return actor


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10**6), hold=st.booleans())
def test_simulate_torch_equals_numpy(seed, hold):
    rng = np.random.default_rng(seed)
    params = CarFollowingParams(max_steps=120, standstill="hold" if hold else "reverse")
    system = DifferentiableClosedLoop("ba", linear_actor(rng.normal(size=6) * 2), params)
    space = default_search_space("ba", control_points=5, params=params)
    points = rng.random((6, space.dim))
    expected = system.simulate(*space.decode(points), space.times)
    actual = system.simulate_torch(*decode(space, torch.tensor(points)), space.times)
    for name in SIGNAL_NAMES:
        np.testing.assert_array_equal(actual[name].numpy(), expected[name], err_msg=name)


def test_gradient_matches_finite_differences():
    params = CarFollowingParams(max_steps=60)
    system = DifferentiableClosedLoop("ba", linear_actor([0.3, -0.2, 0.1, 0.0, 0.2, -0.1]), params)
    space = default_search_space("ba", control_points=4, params=params)
    monitor = TorchMonitor(parse("G (gap - s_safe > -100)").formula)
    points = np.random.default_rng(2).uniform(0.3, 0.7, (1, space.dim))  # no knot ties

    def rho(p, grad=False):
        x = torch.tensor(p, requires_grad=grad)
        value = monitor.robustness(system.simulate_torch(*decode(space, x), space.times)).sum()
        if grad:
            value.backward()
            return x.grad.numpy()
        return float(value)

    analytic = rho(points, grad=True)
    eps = 2e-4  # the observations are float32: much smaller steps difference their rounding
    numeric = np.zeros_like(points)
    for j in range(space.dim):
        up, down = points.copy(), points.copy()
        up[0, j] += eps
        down[0, j] -= eps
        numeric[0, j] = (rho(up) - rho(down)) / (2 * eps)
    np.testing.assert_allclose(analytic, numeric, rtol=2e-3, atol=1e-3)


def test_gradient_falsifier_breaks_a_weak_policy():
    params = CarFollowingParams(max_steps=250)
    system = DifferentiableClosedLoop("ba", linear_actor([0.5, -0.3, 0, 0, 0, 0.0]), params)
    space = default_search_space("ba", control_points=6, params=params)
    result = falsify(system, SAFETY, space, method="gradient", budget=40, seed=0)
    assert result.falsified
    assert result.robustness < 0


def test_sb3_actor_is_the_evaluations_deterministic_policy():
    stable_baselines3 = pytest.importorskip("stable_baselines3")
    from frarl.car_following.envs.car_following import CarFollowingEnv
    from frarl.car_following.training.envs import closed_loop_system
    from frarl.policy import deterministic_policy

    model = stable_baselines3.PPO("MlpPolicy", CarFollowingEnv(system="ba"), seed=0, device="cpu")
    obs = np.random.default_rng(0).normal(size=(16, 5)).astype(np.float32)
    system = closed_loop_system(model, "ba")
    assert isinstance(system, DifferentiableClosedLoop)
    with torch.no_grad():
        actions = system.actor(torch.as_tensor(obs)).numpy()
    np.testing.assert_array_equal(actions, deterministic_policy(model)(obs))
    assert all(not p.requires_grad for p in system.actor.parameters())
    assert all(p.requires_grad for p in model.policy.parameters())  # the agent is untouched
