"""Issue 25.10: the core stands alone; car following and the examples are its clients.

Two checks of the layout of docs/architecture.md:

- statically, no core module (every module of ``frarl`` outside ``frarl/car_following/`` and
  ``frarl/examples/``) has an import of a client: an ``import``/``from`` statement anywhere in
  its source (a lazy one inside a function counts) or an ``importlib.import_module`` /
  ``__import__`` of a literal client name;
- dynamically, with every ``frarl.car_following`` import blocked (a ``sys.meta_path`` finder
  raising ImportError), a fresh interpreter imports the core and trains the pendulum both
  through the Python API (SB3 PPO + :class:`frarl.FrarlCallback`) and through the generic
  trainer (``frarl.train`` of ``frarl/examples/pendulum.yaml`` with tiny steps), and the
  FRARL rounds run in both; ``frarl evaluate`` and ``frarl falsify`` then test that run.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

import frarl

PACKAGE = Path(frarl.__file__).parent
CLIENTS = ("frarl.car_following", "frarl.examples")


def _is_client(name: str) -> bool:
    return any(name == c or name.startswith(c + ".") for c in CLIENTS)


def client_imports(source: str, module: str) -> list[str]:
    """The client modules ``source`` (module ``module``) imports, each as ``line: name``."""
    found = []
    package = module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the module's package
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            names = [base] + [f"{base}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            first = node.args[0]
            if called in ("import_module", "__import__") and isinstance(first, ast.Constant):
                names = [str(first.value)]
        found += [f"{node.lineno}: {n}" for n in names if _is_client(n)]
    return found


def core_modules() -> dict[str, Path]:
    """Every core module of the installed package, by dotted name."""
    modules = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = ("frarl", *path.relative_to(PACKAGE).with_suffix("").parts)
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        if not _is_client(name):
            modules[name] = path
    return modules


def test_the_checker_sees_every_kind_of_client_import():
    planted = textwrap.dedent(
        """
        import importlib
        from frarl.car_following.envs import dynamics
        from frarl import car_following
        from .car_following import shield

        def later():
            import frarl.examples.pendulum
            return importlib.import_module("frarl.car_following.training.world")
        """
    )
    found = client_imports(planted, "frarl.training_like")
    assert len({line.split(":")[0] for line in found}) == 5, found
    assert client_imports("import frarl.callback\nfrom frarl import rarl\n", "frarl.x") == []


def test_no_core_module_imports_a_client():
    modules = core_modules()
    assert {"frarl", "frarl.callback", "frarl.training.trainer", "frarl.cli"} <= set(modules)
    assert len(modules) > 30  # the walk found the package, not an empty folder
    offenders = {
        name: hits
        for name, path in modules.items()
        if (hits := client_imports(path.read_text(encoding="utf-8"), name))
    }
    assert offenders == {}


BLOCKED_RUN = """
import importlib.abc
import json
import sys


class BlockCarFollowing(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "frarl.car_following" or name.startswith("frarl.car_following."):
            raise ImportError(f"blocked for this test: {name}")
        return None


sys.meta_path.insert(0, BlockCarFollowing())

import frarl

try:
    import frarl.car_following.envs.dynamics  # noqa: F401
except ImportError:
    blocked = True
else:
    blocked = False

from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from frarl.examples import pendulum
from frarl.training.config import load_config

# (i) the Python API: SB3's PPO with the public callback
env = make_vec_env("frarl/Pendulum-v0", 2, seed=0, wrapper_class=frarl.ScenarioWrapper)
model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0)
callback = frarl.FrarlCallback(
    pendulum.SPEC_PATH,
    pendulum.search_space(),
    every_iterations=1,
    n_scenarios=2,
    warmup_steps=0,
    budget=20,
    max_runs=1,
)
model.learn(384, callback=callback)

# (ii) the generic trainer on the shipped config (tiny steps, from sys.argv[1])
out = frarl.train(load_config(sys.argv[1]), sys.argv[2], progress=False)

# (iii) the CLI on that run: evaluate and falsify go through the core's World
from frarl.cli import main

codes = [
    main(["evaluate", str(out), "--n", "4", "--json"]),
    main(["falsify", str(out), "--runs", "1", "--budget", "20", "--json"]),
]

print(json.dumps({
    "blocked": blocked,
    "api_rounds": callback.rounds,
    "run": str(out),
    "cli_codes": codes,
    "loaded": sorted(m for m in sys.modules if m.startswith("frarl.car_following")),
}))
"""


@pytest.mark.filterwarnings("ignore")
def test_the_core_trains_the_pendulum_with_car_following_blocked(tmp_path):
    example = PACKAGE / "examples" / "pendulum.yaml"
    cfg = yaml.safe_load(example.read_text(encoding="utf-8"))
    cfg.update(total_steps=512, warmup_steps=0)
    cfg["ppo"].update(n_steps=64, batch_size=64, n_epochs=1)
    cfg["env"]["n_envs"] = 2
    cfg["falsification"].update(
        spec=str(example.parent / cfg["falsification"]["spec"]),
        every_iterations=1,
        n_scenarios=2,
        budget=20,
        max_runs=1,
    )
    cfg["evaluation"] = {"every_steps": 256, "n_scenarios": 4}
    cfg["checkpoint"] = {"every_steps": 256}
    config = tmp_path / "pendulum_tiny.yaml"
    config.write_text(yaml.safe_dump(cfg), encoding="utf-8")
    script = tmp_path / "blocked_run.py"
    script.write_text(BLOCKED_RUN, encoding="utf-8")
    done = subprocess.run(
        [sys.executable, str(script), str(config), str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["blocked"] is True  # the finder works: car following cannot be imported
    assert report["loaded"] == []
    assert report["api_rounds"] >= 1
    assert report["cli_codes"][0] == 0
    assert report["cli_codes"][1] in (0, 1)  # 1: the tiny policy was falsified
    run = Path(report["run"])
    status = json.loads((run / "status.json").read_text(encoding="utf-8"))
    assert status["state"] == "finished"
    assert status["steps"] == 512
    rows = (run / "falsification_log.csv").read_text(encoding="utf-8").splitlines()
    assert len(rows) >= 2  # a header and at least one FRARL round of the generic trainer
    assert (run / "model.zip").is_file()
    assert (run / "curves.csv").is_file()


REGISTRATION_RUN = """
import json
import sys

import gymnasium

import frarl

registered = all(env_id in gymnasium.registry for env_id in frarl.ENV_IDS)
before = sorted(m for m in sys.modules if m.startswith("frarl.car_following"))
env = gymnasium.make("frarl:frarl/BA-v0")
from frarl.car_following.envs.dynamics import DEFAULT_PARAMS

print(json.dumps({
    "registered": registered,
    "before": before,
    "limit": env.spec.max_episode_steps,
    "max_steps": DEFAULT_PARAMS.max_steps,
    "obs": list(env.reset(seed=0)[0].shape),
}))
"""


def test_import_frarl_registers_the_car_following_ids_without_importing_them():
    done = subprocess.run(
        [sys.executable, "-c", REGISTRATION_RUN],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["registered"] is True
    assert report["before"] == []  # registered by entry-point strings, nothing imported
    assert report["limit"] == report["max_steps"] == 500  # TimeLimit = the simulator's episode
    assert report["obs"] == [5]
