"""The shipped FRARL specs and example traces: meaning, verdicts, hand-computed robustness."""

from __future__ import annotations

import importlib.util

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mtlfalsify import Trace, load_all, read_trace
from mtlfalsify.cli import main
from mtlfalsify.demo import EXPECTED, SUITES, check_examples
from mtlfalsify.demo import main as demo_main
from mtlfalsify.resources import EXAMPLES_DIR, REPOSITORY_ROOT, shipped_spec
from mtlfalsify.semantics import reference
from mtlfalsify.syntax import parse_formula

#: The signals the FRARL environments emit (the contract with the environment issue).
FRARL_SIGNALS = {"gap", "v_ego", "v_lead", "a_ego", "a_lead"}
SPEC_FILES = ("frarl/ba.mtl", "frarl/acc.mtl")
FRARL_TRACES = sorted((EXAMPLES_DIR / "frarl").glob("*.csv"))


def test_spec_names_and_formulas():
    ba = load_all(shipped_spec("frarl/ba.mtl"))
    acc = load_all(shipped_spec("frarl/acc.mtl"))
    assert list(ba) == ["safety", "safe_distance"]  # safety first: the falsifier uses it
    assert list(acc) == ["safety", "safe_distance", "keep_up"]
    # eq. (9): G (not collision and not reverse), collision = gap <= 0, reverse = v_ego < 0
    safety = parse_formula("G (!(gap <= 0) & !(v_ego < 0))")
    # eq. (12) with a_max = 10 m/s^2 and delta = 0.3 s
    s_safe = "(v_ego^2 - v_lead^2) / (2 * 10) + v_ego * 0.3"
    safe_distance = parse_formula(f"G (gap >= {s_safe})")
    keep_up = parse_formula(f"G (gap > {s_safe} -> F[0, 5] (v_ego >= v_lead - 0.5))")
    for specs in (ba, acc):
        assert specs["safety"].formula == safety
        assert specs["safe_distance"].formula == safe_distance
    assert acc["keep_up"].formula == keep_up


@pytest.mark.parametrize("relative", SPEC_FILES)
def test_signal_names_are_documented_and_canonical(relative, capsys):
    path = shipped_spec(relative)
    header = path.read_text().split("\nconst", 1)[0]
    for name in FRARL_SIGNALS:
        assert f"#   {name} " in header
    for spec in load_all(path).values():
        assert spec.signals <= FRARL_SIGNALS
    assert main(["fmt", "--check", str(path)]) == 0  # shipped files are in canonical form
    readme = (REPOSITORY_ROOT / "README.md").read_text()
    assert all(f"`{name}`" in readme for name in FRARL_SIGNALS)


def test_every_example_has_an_expected_verdict_for_every_spec():
    results = list(check_examples())
    assert {path.stem for path, _, _ in results} == set(EXPECTED)
    for trace_path, spec_path, result in results:
        expected = EXPECTED[trace_path.stem][result.name]
        assert result.satisfied is expected, (trace_path.name, spec_path.name, result.name)
    # each spec is both satisfied and violated by some example
    for name in ("safety", "safe_distance", "keep_up"):
        verdicts = {EXPECTED[trace.stem][name] for trace in FRARL_TRACES}
        assert verdicts == {True, False}, name


@pytest.mark.parametrize("trace_path", FRARL_TRACES, ids=lambda path: path.stem)
def test_robustness_matches_a_hand_computation(trace_path):
    table = pd.read_csv(trace_path)
    gap, v_ego, v_lead = (table[name].to_numpy() for name in ("gap", "v_ego", "v_lead"))
    trace = read_trace(trace_path)
    specs = load_all(shipped_spec("frarl/acc.mtl"))
    # rho(G (!(gap <= 0) & !(v_ego < 0)), 0) = min_i min(gap_i, v_ego_i)
    assert specs["safety"].robustness(trace) == min(gap.min(), v_ego.min())
    s_safe = (v_ego**2 - v_lead**2) / 20 + v_ego * 0.3
    np.testing.assert_allclose(specs["safe_distance"].robustness(trace), (gap - s_safe).min())


@pytest.mark.parametrize("trace_path", FRARL_TRACES, ids=lambda path: path.stem)
def test_fast_engine_agrees_with_the_reference_engine(trace_path):
    trace = read_trace(trace_path)
    for spec in load_all(shipped_spec("frarl/acc.mtl")).values():
        expected = reference.robustness_signal(spec.formula, trace)
        np.testing.assert_array_equal(spec.robustness_signal(trace), expected)


@settings(max_examples=25, deadline=None)
@given(data=st.data(), n=st.integers(1, 60), batch=st.sampled_from([None, 3]))
def test_fast_engine_agrees_with_reference_on_random_non_uniform_traces(data, n, batch):
    steps = data.draw(arrays(np.float64, n, elements=st.floats(0.01, 2.0)))
    times = np.cumsum(steps) - steps[0]
    shape = (n,) if batch is None else (batch, n)
    signals = {
        name: data.draw(arrays(np.float64, shape, elements=st.floats(low, high)))
        for name, low, high in [("gap", -5, 60), ("v_ego", -2, 35), ("v_lead", 0, 35)]
    }
    trace = Trace(times, signals)
    for spec in load_all(shipped_spec("frarl/acc.mtl")).values():
        expected = reference.robustness_signal(spec.formula, trace)
        np.testing.assert_array_equal(spec.robustness_signal(trace), expected)
        np.testing.assert_array_equal(
            spec.satisfaction_signal(trace), reference.satisfaction_signal(spec.formula, trace)
        )


def test_demo_prints_every_verdict_and_exits_0(capsys):
    assert demo_main() == 0
    out = capsys.readouterr().out
    sections = out.split("\n\n")
    assert [section.splitlines()[0] for section in sections[1:-1]] == [
        "specs/frarl/acc.mtl",
        "specs/frarl/ba.mtl",
        "examples/basic/spec.mtl",
    ]
    rows = [line.split() for line in out.splitlines() if line.startswith("  ")]
    rows = [row for row in rows if row[0] != "spec"]  # drop the headings
    assert len(rows) == len(list(check_examples())) == 27
    assert all(row[-1] == "yes" for row in rows)
    collision = [row for row in rows if row[:2] == ["safety", "collision.csv"]]
    assert (
        collision
        == [
            [
                "safety",
                "collision.csv",
                "-0.32",
                "VIOLATED",
                "gap",
                "<=",
                "0",
                "at",
                "t",
                "=",
                "4.24",
                "yes",
            ]
        ]
        * 2
    )
    assert sections[-1] == "all 27 verdicts are the ones the example traces were built to show\n"
    assert {spec_dir for _, spec_dir in SUITES} == {
        shipped_spec("frarl/ba.mtl").parent,
        EXAMPLES_DIR / "basic",
    }


def test_committed_examples_are_what_the_script_generates(tmp_path, capsys):
    location = EXAMPLES_DIR / "make_examples.py"
    module_spec = importlib.util.spec_from_file_location("make_examples", location)
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    module.main(tmp_path)
    generated = sorted(path.relative_to(tmp_path) for path in tmp_path.rglob("*.csv"))
    committed = sorted(path.relative_to(EXAMPLES_DIR) for path in EXAMPLES_DIR.rglob("*.csv"))
    assert generated == committed
    for relative in generated:
        assert (tmp_path / relative).read_bytes() == (EXAMPLES_DIR / relative).read_bytes()
    rows = {path.stem: len(read_trace(tmp_path / path)) for path in generated}
    assert all(100 <= count <= 250 for count in rows.values()), rows
    assert np.allclose(np.diff(read_trace(tmp_path / "frarl/lagging.csv").times), 0.04)  # 25 Hz
