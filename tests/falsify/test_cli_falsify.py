import json

import numpy as np
import pytest

from mtlfalsify import cli
from mtlfalsify.falsify import FalsificationResult, falsify
from mtlfalsify.resources import SPECS_DIR
from mtlfalsify.spec import load
from mtlfalsify.systems import ChasingCars

ARCH = str(SPECS_DIR / "arch")


def main(*argv):
    return cli.main(["falsify", "--no-progress", *argv])


def test_cc1_smoke_falsifies_and_the_saved_trace_is_checked(tmp_path, capsys):
    out = tmp_path / "cc1"
    code = main(
        "--system",
        "chasing-cars",
        "--spec",
        f"{ARCH}/CC1.mtl",
        "--budget",
        "300",
        "--out",
        str(out),
    )
    assert code == 1
    table = capsys.readouterr().out
    assert "falsified 1/1 runs" in table
    saved = FalsificationResult.load(out)
    assert saved.falsified
    assert saved.robustness < 0
    # the saved CSV violates the spec: `mtlfalsify check` exits 1 on it
    assert cli.main(["check", str(out / "trace.csv"), f"{ARCH}/CC1.mtl"]) == 1
    assert cli.main(["check", str(out / "trace.csv"), str(out / "spec.mtl")]) == 1
    spec = load(f"{ARCH}/CC1.mtl")
    assert spec.robustness(saved.trace) == pytest.approx(saved.robustness)
    data = json.loads((out / "result.json").read_text())
    assert data["schema_version"] == 1
    assert data["method"] == "cross-entropy"
    assert data["simulations_to_falsification"] <= data["simulations"] <= 300


def test_not_falsified_within_budget_exits_0(tmp_path, capsys):
    # CC4 is the hard one: five uniform samples do not falsify it (robustness stays positive)
    code = main(
        "--system",
        "chasing-cars",
        "--spec",
        f"{ARCH}/CC4.mtl",
        "--method",
        "uniform",
        "--budget",
        "5",
        "--option",
        "samples=5",
    )
    assert code == 0
    assert "falsified 0/1 runs" in capsys.readouterr().out


def test_several_runs_and_workers(tmp_path, capsys):
    out = tmp_path / "runs"
    code = main(
        "--system",
        "chasing-cars",
        "--spec",
        f"{ARCH}/CC2.mtl",
        "--runs",
        "2",
        "--workers",
        "2",
        "--seed",
        "4",
        "--budget",
        "100",
        "--out",
        str(out),
    )
    assert code == 1
    assert sorted(p.name for p in out.iterdir()) == ["run-1", "run-2"]
    assert [FalsificationResult.load(out / f"run-{i}").seed for i in (1, 2)] == [4, 5]


def test_existing_output_needs_force(tmp_path, capsys):
    out = tmp_path / "taken"
    out.mkdir()
    args = (
        "--system",
        "chasing-cars",
        "--spec",
        f"{ARCH}/CC1.mtl",
        "--budget",
        "100",
        "--out",
        str(out),
    )
    assert main(*args) == 2
    assert "without --force" in capsys.readouterr().err
    assert main(*args, "--force") == 1
    assert (out / "result.json").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--system", "chasing-car", "--spec", f"{ARCH}/CC1.mtl"], "did you mean 'chasing-cars'"),
        (
            ["--system", "chasing-cars", "--spec", f"{ARCH}/CC1.mtl", "--method", "cross"],
            "unknown falsifier",
        ),
        (
            ["--system", "chasing-cars", "--spec", f"{ARCH}/CC1.mtl", "--option", "famly=gaussian"],
            "did you mean 'family'",
        ),
        (
            ["--system", "chasing-cars", "--spec", f"{ARCH}/CC1.mtl", "--option", "family"],
            "KEY=VALUE",
        ),
        (["--system", "chasing-cars", "--spec", "no/such.mtl"], "no/such.mtl"),
        (["--system", "chasing-cars", "--spec", f"{ARCH}/CC1.mtl", "--budget", "0"], "positive"),
        (["--system", "chasing-cars", "--spec", f"{ARCH}/CC1.mtl", "--instance", "7"], "instances"),
        (
            ["--system", "chasing-cars", "--spec", f"{ARCH}/CC1.mtl", "--spec-name", "CC9"],
            "unknown spec",
        ),
        (["--system", "mtlfalsify.trace:Trace", "--spec", f"{ARCH}/CC1.mtl"], "without arguments"),
        (["--system", "json:JSONDecoder", "--spec", f"{ARCH}/CC1.mtl"], "no simulate"),
        (["--spec", f"{ARCH}/CC1.mtl"], ""),
        (
            ["--system", "chasing-cars", "--spec", f"{ARCH}/CC1.mtl", "--corners", "-1"],
            "--corners must be an integer in [0, 100,000], got -1",
        ),
        (
            ["--system", "chasing-cars", "--spec", f"{ARCH}/CC1.mtl", "--corners", "100001"],
            "--corners must be an integer in [0, 100,000]",
        ),
        (
            ["--system", "chasing-cars", "--spec", f"{ARCH}/CC1.mtl", "--corners", "two"],
            "argument --corners: invalid int value",
        ),
        (
            ["--system", "at", "--spec", f"{ARCH}/AT1.mtl", "--corners", "4", "--no-corners"],
            "not allowed with argument --corners",
        ),
    ],
)
def test_bad_input_exits_2(argv, message, capsys):
    assert main(*argv) == 2
    assert message in capsys.readouterr().err


def test_spec_signals_missing_from_the_system_exit_2(tmp_path, capsys):
    spec = tmp_path / "bad.mtl"
    spec.write_text("spec S = G (speed <= 3)\n")
    assert main("--system", "chasing-cars", "--spec", str(spec), "--budget", "10") == 2
    assert "speed" in capsys.readouterr().err


@pytest.mark.parametrize("method", ["uniform", "montecarlo", "cross-entropy"])
def test_cc1_python_api_smoke(method):
    system = ChasingCars()
    result = falsify(
        system,
        load(f"{ARCH}/CC1.mtl"),
        system.default_search_space(),
        method=method,
        budget=200,
        seed=0,
    )
    assert result.falsified
    assert result.trace["y5"].shape == (1001,)
    assert np.all(np.diff(np.asarray(result.controls["throttle"]["times"])) >= 5.0)


def test_top_level_falsify_is_callable():
    import mtlfalsify

    system = ChasingCars()
    spec = load(f"{ARCH}/CC1.mtl")
    result = mtlfalsify.falsify(system, spec, system.default_search_space(), budget=100)
    assert result.falsified
    assert mtlfalsify.falsify.SearchSpace is not None


def test_help_names_every_built_in_falsifier(capsys):
    from mtlfalsify.falsify.registry import BUILTIN_FALSIFIERS

    assert cli.main(["falsify", "--help"]) == 0
    shown = " ".join(capsys.readouterr().out.split())  # argparse wraps the help
    assert all(name in shown for name in BUILTIN_FALSIFIERS)


def test_corner_phase_from_the_command_line(tmp_path, capsys):
    """AT1's counterexample (full throttle, no brake) is signal corner 3; --no-corners misses it."""
    common = ["--system", "at", "--spec", f"{ARCH}/AT1.mtl", "--budget", "60"]
    assert main(*common, "--out", str(tmp_path / "on")) == 1
    saved = json.loads((tmp_path / "on" / "result.json").read_text())
    assert saved["corners"] == 4 + 4 + 4
    assert saved["simulations_to_falsification"] == 3
    assert main(*common, "--no-corners", "--out", str(tmp_path / "off")) == 0
    assert json.loads((tmp_path / "off" / "result.json").read_text())["corners"] == 0
    assert main(*common, "--corners", "2", "--out", str(tmp_path / "two")) == 0  # 00, 01 only
    assert cli.main(["falsify", "--help"]) == 0
    shown = " ".join(capsys.readouterr().out.split())
    assert "--corners N" in shown
    assert "--no-corners no corner phase" in shown
