"""evaluate() on hand-built scenario sets, against closed-form kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frarl.car_following.envs.dynamics import Outcome
from frarl.car_following.evaluation import evaluate, summarize_episodes
from frarl.car_following.scenarios.base import ScenarioSet
from mtlfalsify.errors import ConfigError

DT = 0.04


def constant(action):
    def policy(obs):
        return np.full((len(obs), 1), action, dtype=np.float32)

    return policy


def leader_set(accels, v0=20.0, gap0=30.0):
    """Leaders at constant acceleration ``accels[i]`` for 500 steps, all at v0 and gap0."""
    accels = np.asarray(accels, dtype=float)
    n = accels.size
    return ScenarioSet(np.repeat(accels[:, None], 500, axis=1), [v0] * n, [gap0] * n, name="hand")


def test_constant_braking_reverses_every_episode():
    # ego at 20 m/s braking at a_max = 10 m/s^2: v_k = 20 - 0.4 k, v_50 = 0, v_51 < 0 (reverse)
    m = evaluate(constant(-1.0), leader_set([0.0, 0.0, 0.0]), system="ba")
    assert m.reverse_rate == 1.0
    assert m.collision_rate == 0.0
    assert m.mean_length == 51
    assert m.mean_reward == -1.0  # eq. (13): one -1 at the failing step
    assert m.mean_safe_distance_violations == 0  # the ego only falls back
    # safety robustness = min over samples of min(gap, v_ego) = v_51 = -0.4
    assert m.robustness["safety"].min == pytest.approx(-0.4)
    assert m.robustness["safety"].violated_rate == 1.0


def test_full_throttle_crashes_and_violations_match_closed_form():
    # ego accelerates at 10 m/s^2 behind a constant-speed leader: gap(t) = 30 - 5 t^2,
    # collision at the first step with t >= sqrt(6) s
    m = evaluate(constant(1.0), leader_set([0.0, 0.0]), system="ba")
    k_collision = math.ceil(math.sqrt(6.0) / DT)
    assert m.collision_rate == 1.0
    assert m.reverse_rate == 0.0
    assert m.mean_length == k_collision == 62
    # s_safe(t) = ((20 + 10 t)^2 - 20^2) / 20 + 0.3 (20 + 10 t) = 5 t^2 + 23 t + 6;
    # gap < s_safe  <=>  10 t^2 + 23 t - 24 > 0  <=>  t > (-23 + sqrt(23^2 + 960)) / 20
    t_violate = (-23 + math.sqrt(23**2 + 960)) / 20
    first = math.ceil(t_violate / DT)
    assert m.mean_safe_distance_violations == k_collision - first + 1 == 43
    # safety robustness at the collision sample: gap = 30 - 5 (62 * 0.04)^2
    assert m.robustness["safety"].min == pytest.approx(30 - 5 * (62 * DT) ** 2)


def test_rates_on_a_mixed_set():
    # three leaders at constant speed (the full-throttle ego crashes) and one that accelerates
    # like the ego (the gap stays 30 m; the episode is truncated, no failure)
    m = evaluate(constant(1.0), leader_set([0.0, 10.0, 0.0, 0.0]), system="ba")
    assert m.collision_rate == 0.75
    assert m.reverse_rate == 0.0
    assert m.mean_reward == -0.75
    assert m.n_episodes == 4
    assert m.robustness["safety"].violated_rate == 0.75


def test_acc_reward_penalises_slow_driving():
    # coasting ego at 20 m/s behind a leader that speeds up: v_ego < v_lead, s > s_safe ->
    # -0.05 exp(-5 v_ego / v_lead) per step (eq. 14, third case), no failure
    m = evaluate(constant(0.0), leader_set([1.0], gap0=50.0), system="acc")
    assert m.collision_rate == 0.0
    assert m.reverse_rate == 0.0
    assert -0.05 * 500 < m.mean_reward < 0


def test_specs_false_skips_traces_and_gives_the_same_rates():
    scenarios = leader_set([0.0, 10.0, 0.0, 0.0])
    with_specs = evaluate(constant(1.0), scenarios, system="ba")
    without = evaluate(constant(1.0), scenarios, system="ba", specs=False)
    assert without.robustness == {}
    assert without.collision_rate == with_specs.collision_rate
    assert without.mean_safe_distance_violations == with_specs.mean_safe_distance_violations


def test_chunked_recording_equals_one_chunk():
    rng = np.random.default_rng(0)
    scenarios = ScenarioSet(
        rng.uniform(-6, 2, size=(10, 500)), rng.uniform(10, 30, 10), rng.uniform(10, 40, 10)
    )
    a = evaluate(constant(0.2), scenarios, system="ba", chunk=3)
    b = evaluate(constant(0.2), scenarios, system="ba", chunk=100)
    assert a == b


def test_summaries_are_json_ready():
    m = summarize_episodes(
        "x",
        [Outcome.COLLISION, Outcome.TIME_LIMIT],
        [-1.0, 0.0],
        [3, 0],
        [10, 500],
        {"safety": [-1.0, np.inf]},
    )
    d = m.to_dict()
    assert d["collision_rate"] == 0.5
    assert d["robustness"]["safety"]["min"] == -1.0
    assert d["robustness"]["safety"]["mean"] == -1.0  # over the finite values
    assert d["min_robustness"] == -1.0
    with pytest.raises(ConfigError, match="empty scenario set"):
        summarize_episodes("x", [], [], [], [])


def test_evaluate_accepts_an_sb3_model(tmp_path):
    from stable_baselines3 import PPO

    from frarl.car_following.envs.vec_env import CarFollowingVecEnv

    scenarios = leader_set([0.0, 0.0])
    model = PPO(
        "MlpPolicy", CarFollowingVecEnv(2, "ba", scenarios, seed=0), n_steps=8, batch_size=8, seed=0
    )
    m = evaluate(model, scenarios, system="ba")
    assert m.n_episodes == 2
    # deterministic: the same model gives the same metrics
    assert evaluate(model, scenarios, system="ba") == m


def test_fast_deterministic_policy_equals_sb3_predict():
    from stable_baselines3 import PPO

    from frarl.car_following.envs.vec_env import CarFollowingVecEnv
    from frarl.policy import deterministic_policy
    from frarl.training.config import PPOConfig
    from frarl.training.ppo import make_ppo

    scenarios = leader_set([0.0, -3.0, 2.0])
    obs = np.random.default_rng(0).normal(size=(50, 5)).astype(np.float32) * 3
    for shared in (True, False):
        cfg = PPOConfig(n_steps=8, batch_size=8, shared_network=shared, log_std_init=-1.0)
        model = make_ppo(cfg, CarFollowingVecEnv(3, "ba", scenarios, seed=0), seed=1)
        model.learn(24)  # move the weights off their initial values
        expected, _ = model.predict(obs, deterministic=True)
        np.testing.assert_allclose(deterministic_policy(model)(obs), expected, rtol=1e-6, atol=1e-7)
    assert isinstance(model, PPO)


def _naive_episode(system, policy, scenario):
    """One episode in the single gymnasium env, step by step: the definitional reference."""
    from frarl.car_following.envs.car_following import CarFollowingEnv

    env = CarFollowingEnv(system, ScenarioSet.from_scenarios([scenario]))
    obs, _ = env.reset(seed=0)
    total, steps, violations = 0.0, 0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs[None, :])[0])
        total += reward
        steps += 1
        violations += bool(info["safe_distance_violation"])
        if terminated or truncated:
            return info["outcome"], total, steps, violations


@settings(max_examples=8, deadline=None)
@given(
    system=st.sampled_from(["ba", "acc"]),
    seed=st.integers(0, 10_000),
    gain=st.floats(-1.0, 1.0),
)
def test_batched_evaluation_matches_single_env_episodes(system, seed, gain):
    rng = np.random.default_rng(seed)
    n = 5
    scenarios = ScenarioSet(
        np.repeat(rng.uniform(-8, 3, size=(n, 20)), 25, axis=1),  # 1-s holds, 500 steps
        rng.uniform(5, 35, n),
        rng.uniform(5, 60, n),
        rng.uniform(5, 35, n),
    )

    def policy(obs):  # a state-feedback policy: brake harder the smaller the gap
        return np.clip(gain + 0.5 * (obs[:, :1] - 0.5) - 0.3 * obs[:, 1:2], -1, 1).astype(
            np.float32
        )

    m = evaluate(policy, scenarios, system=system, specs=False)
    episodes = [_naive_episode(system, policy, scenarios[i]) for i in range(n)]
    assert m.collision_rate == pytest.approx(np.mean([e[0] == "collision" for e in episodes]))
    assert m.reverse_rate == pytest.approx(np.mean([e[0] == "reverse" for e in episodes]))
    assert m.mean_reward == pytest.approx(np.mean([e[1] for e in episodes]), rel=1e-6, abs=1e-9)
    assert m.mean_length == np.mean([e[2] for e in episodes])
    assert m.mean_safe_distance_violations == np.mean([e[3] for e in episodes])


def test_open_gaps_are_drawn_once_for_the_whole_set_whatever_the_chunk():
    # NaN gaps are sampled by the start rule; chunked monitoring must meet the same gaps as a
    # whole-set rollout, not re-draw the first chunk's gaps in every chunk
    rng = np.random.default_rng(3)
    scenarios = ScenarioSet(
        rng.uniform(-3.0, 1.0, size=(12, 500)), rng.uniform(15.0, 30.0, 12), [np.nan] * 12
    )
    whole = evaluate(constant(0.1), scenarios, system="acc", chunk=100)
    chunked = evaluate(constant(0.1), scenarios, system="acc", chunk=5)
    assert chunked == whole
    unmonitored = evaluate(constant(0.1), scenarios, system="acc", specs=False)
    assert unmonitored.mean_reward == whole.mean_reward
