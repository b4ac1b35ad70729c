"""Issue 25.5: ``frarl.check_scenario_env``, run by FrarlCallback before the first step."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

import frarl
from frarl.env_checker import ScenarioEnvError
from frarl.examples import pendulum
from mtlfalsify import parse
from mtlfalsify.falsify import InputSignal, SearchSpace

SPEC = parse("G (abs(x) < 1)")


def cart_space(initial=None, dt: float = 0.1) -> SearchSpace:
    return SearchSpace(
        initial=initial or {"x0": (-0.2, 0.2)},
        inputs={"wind": InputSignal((-1.5, 1.5), control_points=5, interpolation="pchip")},
        horizon=5.0,
        dt=dt,
    )


class Cart(gym.Env):
    """The cart of docs/frarl_library.md, with switches for each misfit the check finds."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    dt = 0.1

    def __init__(self, offset: float = 0.0, noisy: bool = False, nan: bool = False) -> None:
        self.offset, self.noisy, self.nan = offset, noisy, nan

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        s = (options or {}).get("scenario") or {"x0": 0.0, "wind": np.zeros(51)}
        self.x, self.v, self.t = s["x0"] + self.offset, 0.0, 0
        self.wind = np.asarray(s["wind"])
        if self.noisy:  # the global generator, not self.np_random: no replay
            self.x += np.random.normal(0.0, 0.01)  # noqa: NPY002 -- the misfit under test
        return self._obs(), {"signals": {"x": self.x}}

    def step(self, action):
        self.v += 0.1 * (2.0 * float(action[0]) + self.wind[self.t])
        self.x += 0.1 * self.v
        self.t += 1
        x = float("nan") if self.nan and self.t == 3 else self.x
        return self._obs(), -(self.x**2), abs(self.x) > 2, self.t >= 50, {"signals": {"x": x}}

    def _obs(self):
        return np.array([self.x, self.v], dtype=np.float32)


def learn_with(
    space=None, spec=SPEC, env_fn=Cart, env_kwargs=None, wrapper_class=frarl.ScenarioWrapper
):
    venv = make_vec_env(Cart, 1, seed=0, env_kwargs=env_kwargs, wrapper_class=wrapper_class)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0)
    callback = frarl.FrarlCallback(spec, space or cart_space(), env_fn=env_fn)
    try:
        model.learn(64, callback=callback)
    finally:
        assert model.num_timesteps == 0  # refused before the first step


def test_a_well_fitted_cart_passes_and_trains():
    venv = make_vec_env(Cart, 1, seed=0, wrapper_class=frarl.ScenarioWrapper)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0)
    frarl.check_scenario_env(venv, cart_space(), SPEC, model=model, env_fn=Cart)
    model.learn(64, callback=frarl.FrarlCallback(SPEC, cart_space(), env_fn=Cart))
    assert model.num_timesteps == 64


def test_a_name_the_env_looks_up_but_the_space_lacks():
    with pytest.raises(
        ScenarioEnvError,
        match=r"Cart\.reset\(options=\{'scenario': \.\.\.\}\) looked up 'x0' in the scenario, "
        r"which the search space does not have \(its names: \['x_0', 'wind'\]\): name the",
    ):
        learn_with(cart_space({"x_0": (-0.2, 0.2)}))


def test_a_name_of_the_space_the_env_never_reads():
    with pytest.raises(ScenarioEnvError, match=r"Cart never read \['v0'\].*drop them"):
        learn_with(cart_space({"x0": (-0.2, 0.2), "v0": (0.0, 1.0)}))


def test_a_spec_signal_the_env_does_not_report():
    with pytest.raises(
        ScenarioEnvError,
        match=r"the spec reads \['y'\], which the env does not report in info\['signals'\] "
        r"\(it reports \['x'\]\): add them",
    ):
        learn_with(spec=parse("G (abs(y) < 1)"))


def test_a_space_sampled_at_another_step_than_the_env():
    with pytest.raises(
        ScenarioEnvError,
        match=r"Cart steps dt = 0\.1 s but the search space samples its inputs every 0\.05 s",
    ):
        learn_with(cart_space(dt=0.05))


def test_a_scenario_that_does_not_replay():
    with pytest.raises(ScenarioEnvError, match=r"does not replay a scenario.*self\.np_random"):
        learn_with(env_fn=lambda: Cart(noisy=True), env_kwargs={"noisy": True})


def test_a_signal_that_is_not_finite():
    with pytest.raises(
        ScenarioEnvError,
        match=r"sample 3 of trace 0 is nan\): info\['signals'\] must hold finite floats",
    ):
        learn_with(env_fn=lambda: Cart(nan=True), env_kwargs={"nan": True})


def test_copies_that_observe_another_space_than_the_training_envs():
    with pytest.raises(
        ScenarioEnvError,
        match=r"env copies \(env_fn\) have the observation space Box.*\(3,\).*training envs",
    ):
        learn_with(space=pendulum.search_space(), env_fn=pendulum.GustyPendulumEnv)


def doubled(env):
    """A training env whose observations a gymnasium wrapper doubles."""
    twice = gym.wrappers.TransformObservation(env, lambda obs: 2 * obs, env.observation_space)
    return frarl.ScenarioWrapper(twice)


def test_copies_without_the_training_envs_wrappers():
    with pytest.raises(
        ScenarioEnvError,
        match=r"wrapped in \['TransformObservation'\] but the falsifier's env copies \(env_fn\) "
        r"in nothing",
    ):
        learn_with(wrapper_class=doubled)


def test_a_training_env_that_starts_a_scenario_elsewhere_than_the_copies():
    with pytest.raises(
        ScenarioEnvError,
        match=r"the training env starts a scenario of the search space \(through "
        r"options\['scenario'\]\) with x = .*pass env_fn= building it",
    ):
        learn_with(env_kwargs={"offset": 0.5})


def test_a_policy_of_another_env():
    model = PPO("MlpPolicy", make_vec_env("frarl/Pendulum-v0", 1), n_steps=64, batch_size=64)
    with pytest.raises(ScenarioEnvError, match=r"the policy's observation space is Box.*\(3,\)"):
        frarl.check_scenario_env(Cart(), cart_space(), SPEC, model=model)


def test_the_docs_list_exactly_the_checks_the_module_runs():
    import re

    from frarl import env_checker
    from mtlfalsify.resources import REPOSITORY_ROOT

    docs = (REPOSITORY_ROOT / "docs" / "frarl_library.md").read_text()
    section = docs.split("## `frarl.check_scenario_env`")[1].split("\n## ")[0]
    listed = re.findall(r"^\d\. \*\*([a-z ]+)\*\*", section, flags=re.M)
    ran = re.findall(r"^\d\. \*\*([a-z ]+)\*\*", env_checker.__doc__, flags=re.M)
    assert listed == ran == ["spaces", "step", "names", "signals", "replay", "training reset"]


class PlaysItsOwn(gym.Wrapper):
    """A training env that drops ``options`` at reset, so it never plays a given scenario."""

    def reset(self, *, seed=None, options=None):
        return self.env.reset(seed=seed)


def own_scenarios(env):
    return frarl.ScenarioWrapper(PlaysItsOwn(env))


def subprocess_pendulums(wrapper_class=frarl.ScenarioWrapper):
    return make_vec_env(
        "frarl/Pendulum-v0", 2, seed=0, vec_env_cls=SubprocVecEnv, wrapper_class=wrapper_class
    )


def test_a_subprocess_training_env_that_ignores_the_scenario():
    venv = subprocess_pendulums(own_scenarios)
    try:
        with pytest.raises(
            ScenarioEnvError,
            match=r"the training env starts a scenario of the search space \(through "
            r"options\['scenario'\]\) with gust = .*, the falsifier.s closed loop with ",
        ):
            frarl.check_scenario_env(venv, pendulum.search_space(), pendulum.SPEC_PATH)
    finally:
        venv.close()


def test_check_6_resets_sub_env_0_of_a_subprocess_vec_env_and_the_callback_resets_again():
    """The check plays the candidate on sub-env 0 itself; FrarlCallback then resets all envs."""
    space = pendulum.search_space()
    venv = subprocess_pendulums()
    try:
        frarl.check_scenario_env(venv, space, pendulum.SPEC_PATH)
        x0, _ = space.decode(np.random.default_rng(0).random((1, space.dim)))
        assert venv.get_attr("theta", indices=[0]) == [float(x0["theta0"][0])]
        assert venv.get_attr("_n", indices=[0]) == [0]  # the pool set back to none

        seen = {}

        class Probe(BaseCallback):
            def _on_training_start(self):
                seen["obs"] = self.model._last_obs[:, 0].copy()
                seen["theta"] = np.float32(venv.get_attr("theta"))

            def _on_step(self):
                return True

        model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0)
        callback = frarl.FrarlCallback(pendulum.SPEC_PATH, space)
        model.learn(64, callback=CallbackList([callback, Probe()]))
        assert model.num_timesteps == 64
        assert np.array_equal(seen["obs"], seen["theta"])  # the policy saw the envs' state
    finally:
        venv.close()


def test_check_6_on_a_subprocess_vec_env_is_skipped_with_a_warning_when_asked():
    venv = subprocess_pendulums(own_scenarios)
    try:
        with pytest.warns(UserWarning, match=r"check 6 \(training reset\) skipped: the envs "):
            frarl.check_scenario_env(
                venv,
                pendulum.search_space(),
                pendulum.SPEC_PATH,
                reset_remote_env=False,
            )
    finally:
        venv.close()


def test_check_6_on_a_subprocess_vec_env_leaves_training_as_it_was_without_it():
    """Same seed, with and without FrarlCallback: the first observation and VecNormalize's
    statistics at step 0 are the same (the callback's second reset is seeded again and not
    counted by VecNormalize)."""
    from stable_baselines3.common.vec_env import VecNormalize

    def first_state(with_callback):
        venv = VecNormalize(subprocess_pendulums())
        seen = {}

        class Probe(BaseCallback):
            def _on_training_start(self):
                seen["obs"] = self.model._last_obs.copy()
                seen["original"] = self.model._last_original_obs.copy()
                seen["count"] = venv.obs_rms.count
                seen["mean"] = venv.obs_rms.mean.copy()

            def _on_step(self):
                return True

        try:
            model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=3)
            callbacks = [Probe()]
            if with_callback:
                callbacks.insert(
                    0, frarl.FrarlCallback(pendulum.SPEC_PATH, pendulum.search_space())
                )
            model.learn(64, callback=CallbackList(callbacks))
        finally:
            venv.close()
        return seen

    plain, checked = first_state(False), first_state(True)
    assert np.array_equal(plain["obs"], checked["obs"])
    assert np.array_equal(plain["original"], checked["original"])
    assert plain["count"] == checked["count"]
    assert np.array_equal(plain["mean"], checked["mean"])
