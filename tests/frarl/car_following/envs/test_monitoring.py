"""The car-following envs' online spec monitors (issue 13): info["robustness"], dense reward.

At the end of an episode the reported robustness of every shipped spec equals the offline
robustness of the episode's trace exactly; during it, a G spec's value is an upper bound
that never increases. The dense safe-distance term sums to w * (final - initial).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from frarl.car_following.envs.car_following import CarFollowingEnv
from frarl.car_following.envs.vec_env import CarFollowingVecEnv
from frarl.car_following.scenarios import random_scenarios
from mtlfalsify import Trace, load_all, parse
from mtlfalsify.resources import shipped_spec


def _specs(system):
    return load_all(shipped_spec(f"frarl/{system}.mtl"))


def _run(env, actions):
    _, info = env.reset(seed=5)
    history = [info["robustness"]]
    rewards = []
    for action in actions:
        _, reward, terminated, truncated, info = env.step(np.array([action], np.float32))
        history.append(info["robustness"])
        rewards.append(reward)
        if terminated or truncated:
            break
    return history, rewards


@pytest.mark.parametrize("system", ["ba", "acc"])
def test_env_reports_each_spec_robustness_exactly_at_the_end(system):
    env = CarFollowingEnv(system, random_scenarios(4, seed=1), monitor_specs=True)
    actions = np.random.default_rng(2).uniform(-1.0, -0.4, 500)  # brakes into reverse
    history, _ = _run(env, actions)
    trace = env.episode_trace()
    for name, spec in _specs(system).items():
        assert history[-1][name] == spec.robustness(trace), name
        values = [h[name] for h in history if not np.isnan(h[name])]
        assert all(a >= b for a, b in itertools.pairwise(values)), name  # never up
        assert values[0] >= history[-1][name]


def test_dense_safe_distance_term_sums_to_the_robustness_change():
    actions = np.random.default_rng(3).uniform(-1.0, -0.2, 500)
    plain = CarFollowingEnv("ba", random_scenarios(4, seed=1))
    shaped = CarFollowingEnv("ba", random_scenarios(4, seed=1), safe_distance_weight=0.25)
    _, base = _run_plain(plain, actions)
    history, rewards = _run(shaped, actions)
    extra = np.asarray(rewards) - np.asarray(base)
    change = history[-1]["safe_distance"] - history[0]["safe_distance"]
    assert extra.sum() == pytest.approx(0.25 * change)
    assert (extra <= 1e-12).all()  # a running minimum only falls


def _run_plain(env, actions):
    env.reset(seed=5)
    rewards = []
    for action in actions:
        _, reward, terminated, truncated, _ = env.step(np.array([action], np.float32))
        rewards.append(reward)
        if terminated or truncated:
            break
    return None, rewards


def test_vec_env_monitors_each_env_across_auto_resets():
    venv = CarFollowingVecEnv(3, "ba", random_scenarios(6, seed=4), seed=0, monitor_specs=True)
    venv.reset()
    start = venv.simulator.signals()
    episodes = [[{k: float(v[i]) for k, v in start.items()}] for i in range(3)]
    checked = 0
    actions = np.array([[-1.0], [0.3], [-0.7]], np.float32)  # rows 0, 2 brake into reverse
    for _ in range(200):
        venv.step_async(actions)
        _, _, dones, infos = venv.step_wait()
        after = venv.simulator.signals()
        for i in range(3):
            episodes[i].append(infos[i]["signals"])
            if dones[i]:
                rows = episodes[i]
                times = np.arange(len(rows)) * venv.params.dt
                trace = Trace(
                    times,
                    {
                        k: [r[k] for r in rows]
                        for k in ("gap", "v_ego", "v_lead", "s_safe", "a_ego", "a_lead")
                    },
                )
                for name, spec in _specs("ba").items():
                    assert infos[i]["robustness"][name] == spec.robustness(trace), name
                checked += 1
                episodes[i] = [{k: float(v[i]) for k, v in after.items()}]
        if checked >= 2:
            break
    assert checked >= 2


@pytest.mark.parametrize("system", ["ba", "acc"])
def test_the_dense_term_alone_monitors_only_its_spec_and_rewards_the_same(system):
    def rewards(monitor_specs):
        venv = CarFollowingVecEnv(
            3,
            system,
            random_scenarios(6, seed=4),
            seed=0,
            monitor_specs=monitor_specs,
            safe_distance_weight=0.5,
        )
        venv.reset()
        actions = np.random.default_rng(1).uniform(-1.0, 0.5, (120, 3, 1)).astype(np.float32)
        out = []
        for action in actions:
            venv.step_async(action)
            out.append(venv.step_wait()[1])
        return venv, np.array(out)

    dense_only, alone = rewards(False)
    everything, together = rewards(True)
    assert dense_only._monitor.names == ("safe_distance",)
    assert len(everything._monitor.names) == len(_specs(system))
    np.testing.assert_array_equal(alone, together)
    assert (alone != 0).any()


def test_lockstep_state_formula_monitors_equal_the_offline_prefix_at_every_step():
    from frarl.car_following.envs.monitoring import (
        EpisodeMonitor,
        is_state_formula,
        monitored_formulas,
    )

    specs = _specs("ba")
    assert all(is_state_formula(f.child) for f, _ in monitored_formulas("ba").values())
    assert not is_state_formula(parse("G (x > 0) & F[0, 1] (x < 0)").formula)
    for operator in ("prev", "next", "rise", "fall"):  # they read another sample
        assert not is_state_formula(parse(f"x > 0 & {operator}(x < 0)").formula), operator
    monitor = EpisodeMonitor("ba", 3, 0.04)
    assert set(monitor._lockstep) == set(specs)  # the lockstep path is the one under test
    rng = np.random.default_rng(7)
    rows = [[] for _ in range(3)]
    for step in range(60):
        if step in (20, 41):  # rows restart apart, as a VecEnv's envs do
            monitor.restart(np.array([step % 3]))
            rows[step % 3] = []
        sample = {k: rng.uniform(-1.0, 5.0, 3) for k in ("gap", "v_ego", "v_lead")}
        monitor.update(sample)
        for i in range(3):
            rows[i].append({k: v[i] for k, v in sample.items()})
            times = np.arange(len(rows[i])) * 0.04
            trace = Trace(times, {k: [r[k] for r in rows[i]] for k in sample})
            for name, spec in specs.items():
                assert monitor.values(i)[name] == spec.robustness(trace), (step, i, name)
