"""Issue 11: a built wheel, installed outside the checkout, finds its specs, examples, configs.

The wheel is built from a copy of the checkout (so the working tree gets no ``build/``),
installed with ``--no-deps`` into a fresh venv whose only other path is this venv's
site-packages (a ``.pth`` line: the dependencies without reinstalling them, and without the
editable install's finder, which a plain path line does not run). Everything then runs from a
folder outside the checkout, so nothing can come from the source tree.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from mtlfalsify.resources import REPOSITORY_ROOT

pytestmark = pytest.mark.slow

SOURCES = ("pyproject.toml", "README.md", "mtlfalsify", "frarl", "specs", "examples", "configs")


#: Build the wheel into argv[1] and write the warnings setuptools gave to argv[1]/warnings.txt.
BUILD = """
import pathlib, sys, warnings
import setuptools.build_meta as backend
out = sys.argv[1]  # the backend rewrites sys.argv
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    backend.build_wheel(out)
text = "\\n".join(f"{w.category.__name__}: {w.message}" for w in caught)
pathlib.Path(out, "warnings.txt").write_text(text)
"""


def _run(args, cwd, timeout=120, env=None):
    environment = None if env is None else {**os.environ, **env}
    done = subprocess.run(
        args, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=environment
    )
    assert done.returncode in (0, 1), f"{args}: exit {done.returncode}\n{done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A venv with the wheel installed; returns its bin folder."""
    root = tmp_path_factory.mktemp("wheel")
    source = root / "source"
    source.mkdir()
    for name in SOURCES:
        path = REPOSITORY_ROOT / name
        if path.is_dir():  # symlinks=True: mtlfalsify/data/* stay links into the copy
            shutil.copytree(
                path,
                source / name,
                symlinks=True,
                ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"),
            )
        else:
            shutil.copy2(path, source / name)
    pip = [sys.executable, "-m", "pip"]
    # setuptools' own backend, with every warning it gives recorded (as pip wheel
    # --no-build-isolation would build, but pip -q hides the warnings)
    _run([sys.executable, "-c", BUILD, str(root)], source)
    (wheel,) = root.glob("mtlfalsify-*.whl")
    venv = root / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], root)
    python = venv / "bin" / "python"
    _run([*pip, "--python", str(python), "install", "-q", "--no-deps", str(wheel)], root)
    site = _run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], root
    )
    deps = sysconfig.get_paths()["purelib"]  # this venv's packages: torch, SB3, lark, ...
    (Path(site.stdout.strip()) / "_test_dependencies.pth").write_text(deps + "\n")
    return venv / "bin"


def test_the_wheel_ships_its_data_and_not_the_links(installed, tmp_path):
    python = str(installed / "python")
    code = (
        "import mtlfalsify, pathlib; from mtlfalsify.resources import DATA_DIR; "
        "print(mtlfalsify.__file__); print(DATA_DIR); "
        "print(any(p.is_symlink() for p in DATA_DIR.rglob('*')))"
    )
    out = _run([python, "-c", code], tmp_path).stdout.split("\n")
    assert out[0].startswith(str(installed.parent)), "imported from the checkout, not the wheel"
    assert not Path(out[1]).is_relative_to(REPOSITORY_ROOT)
    assert out[2] == "False"


def test_check_runs_on_a_shipped_example(installed, tmp_path):
    python = str(installed / "python")
    code = (
        "from mtlfalsify.resources import shipped_example as e, shipped_spec as s; "
        "print(e('frarl/collision.csv')); print(s('frarl/ba.mtl'))"
    )
    trace, spec = _run([python, "-c", code], tmp_path).stdout.split()
    done = _run([str(installed / "mtlfalsify"), "check", trace, spec], tmp_path)
    assert done.returncode == 1  # the collision example violates the BA safety spec
    assert "VIOLATED" in done.stdout


def test_tiny_frarl_training_from_a_shipped_config(installed, tmp_path):
    code = """
import yaml
from frarl.training.config import config_to_dict, load_config
from mtlfalsify.resources import shipped_config
data = config_to_dict(load_config(shipped_config("ba_frarl.yaml")))
data.update(total_steps=512, warmup_steps=256)
data["ppo"].update(n_steps=32, batch_size=64, n_epochs=1)
data["env"].update(n_envs=4, n_trajectories=200)
data["evaluation"].update(every_steps=0, n_scenarios=20)
data["checkpoint"].update(every_steps=0)
data["falsification"].update(every_iterations=1, n_scenarios=2, budget=50, max_runs=1)
open("tiny.yaml", "w").write(yaml.safe_dump(data))
"""
    python = str(installed / "python")
    _run([python, "-c", code], tmp_path)
    env = {**os.environ, "PYTHONPATH": ""}
    args = [str(installed / "frarl"), "train", "tiny.yaml", "--out", "run", "--no-progress"]
    done = subprocess.run(
        [*args, "--no-final-eval"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=180,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "run" / "model.zip").is_file()
    rounds = (tmp_path / "run" / "falsification_log.csv").read_text().splitlines()
    assert len(rounds) >= 2  # a header and at least one FRARL round after the warm-up


def test_the_wheel_builds_without_setuptools_warnings(installed):
    """Issue 25 item 9: no "Package would be ignored" (include-package-data = false)."""
    warnings = (installed.parent.parent / "warnings.txt").read_text()
    assert warnings == ""


def test_the_wheel_ships_the_pendulum_example(installed, tmp_path):
    """Issue 25 item 9: frarl/examples/pendulum.{yaml,mtl}, and its config loads from there."""
    code = (
        "import frarl.examples.pendulum as p; from frarl.training.config import load_config; "
        "cfg = load_config(p.CONFIG_PATH); print(p.__file__); print(cfg.falsification.spec); "
        "print(p.SPEC_PATH.is_file(), p.CONFIG_PATH.is_file(), cfg.env.id)"
    )
    out = _run([str(installed / "python"), "-c", code], tmp_path).stdout.split("\n")
    assert out[0].startswith(str(installed.parent)), "imported from the checkout, not the wheel"
    assert out[1].startswith(str(installed.parent))
    assert out[2] == "True True frarl/Pendulum-v0"


def test_the_wheel_marks_both_packages_typed(installed, tmp_path):
    """Issue 25 item 11 (PEP 561): py.typed ships in the wheel and lands beside each package."""
    (wheel,) = installed.parent.parent.glob("mtlfalsify-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
    assert {"mtlfalsify/py.typed", "frarl/py.typed"} <= names
    code = (
        "import pathlib, frarl, mtlfalsify; "
        "print(*(pathlib.Path(m.__file__).with_name('py.typed').is_file() "
        "for m in (mtlfalsify, frarl))); print(mtlfalsify.__file__)"
    )
    out = _run([str(installed / "python"), "-c", code], tmp_path).stdout.split("\n")
    assert out[0] == "True True"
    assert out[1].startswith(str(installed.parent)), "imported from the checkout, not the wheel"


def test_the_installed_wheel_compiles_and_runs_the_c_update(installed, tmp_path):
    """The C update's source ships in the wheel, and a monitor there takes its fast path."""
    (wheel,) = installed.parent.parent.glob("mtlfalsify-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        assert "mtlfalsify/online/native_update.c" in archive.namelist()
    code = (
        "from mtlfalsify import parse; m = parse('G[0, 1] (x > 0)').online(); "
        "out = [m.update(float(t), x=float(t)) for t in range(4)]; "
        "print(type(m.update).__name__, out[-1].robustness.tolist())"
    )
    env = {"MTLFALSIFY_NATIVE": "on", "MTLFALSIFY_CACHE_DIR": str(tmp_path / "cache")}
    run = _run([str(installed / "python"), "-c", code], tmp_path, timeout=600, env=env)
    assert run.stdout.split("\n")[0] == "Update [1.0]", run.stderr[-3000:]
