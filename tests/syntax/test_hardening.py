"""Issue 10, spec-language items: line breaks, BOM, CRLF, digits (2); DAG-linear passes (6);
huge numbers and bounds (10); nesting depth (11); ``fmt`` resolves (13).

Each test drives the user's entry points (``mtlfalsify check``/``fmt`` through ``main``, or
``parse_specs``) with the input of the defect report; each failed before the fix.
"""

from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest

from mtlfalsify import Trace, parse
from mtlfalsify.cli import main
from mtlfalsify.errors import SpecError, SpecSemanticError, SpecSyntaxError
from mtlfalsify.semantics import reference
from mtlfalsify.semantics.robustness import compile_formula
from mtlfalsify.syntax import ast, parse_formula, parse_specs
from mtlfalsify.syntax.printer import DISPLAY_LIMIT, format_formula

TRACE = "time,x,y\n0,1,2\n0.5,2,3\n1,3,-1\n"


@pytest.fixture
def trace_csv(tmp_path):
    path = tmp_path / "trace.csv"
    path.write_text(TRACE)
    return str(path)


def run(capsys, *argv):
    """``main(argv)`` -> (exit code, stdout, stderr)."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def write(tmp_path, text, name="s.mtl"):
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8"))
    return str(path)


# ---------------------------------------------------------------------------- item 2


ODD_BREAKS = ["\u2028", "\u2029", "\x85", "\f", "\v", "\x1c", "\x1d", "\x1e", "\r"]


@pytest.mark.parametrize("char", ODD_BREAKS, ids=[f"U+{ord(c):04X}" for c in ODD_BREAKS])
def test_a_line_break_in_a_comment_cannot_swallow_a_spec(tmp_path, trace_csv, capsys, char):
    # was: the comment ran to the next \n and silently dropped spec a (fmt deleted it)
    spec = write(tmp_path, f"spec b = y > 0\n# c{char}spec a = x > 100\n")
    for argv in (["check", trace_csv, spec], ["fmt", spec]):
        code, out, err = run(capsys, *argv)
        assert code == 2
        assert out == ""
        assert err.startswith(f"{spec}:2:4: error: line break character U+{ord(char):04X} (")
        assert "only a newline (\\n or \\r\\n) ends a line" in err
        assert "\n    # c?spec a = x > 100\n       ^" in err  # shown as '?', caret under it


@pytest.mark.parametrize("char", ["\u2028", "\f", "\v"])
def test_odd_line_breaks_between_tokens_are_rejected_too(char):
    with pytest.raises(SpecSyntaxError, match="line break character") as caught:
        parse_specs(f"spec a =\n  x >{char}0\n")
    assert (caught.value.line, caught.value.column) == (2, 6)


def test_a_byte_order_mark_is_accepted_and_fmt_drops_it(tmp_path, trace_csv, capsys):
    spec = write(tmp_path, "\ufeffspec a = x > 0\n")
    assert run(capsys, "check", trace_csv, spec)[0] == 0
    assert run(capsys, "fmt", spec)[1] == "spec a = x > 0\n"
    assert run(capsys, "fmt", "--check", spec)[0] == 1
    assert parse_specs("\ufeffspec a = x > 0") == {"a": parse_formula("x > 0")}


def test_fmt_check_fails_on_crlf_and_prints_lf(tmp_path, trace_csv, capsys):
    spec = write(tmp_path, "spec a = x > 0  # c\r\nspec b = y > 0\r\n")
    assert run(capsys, "check", trace_csv, spec)[0] == 0  # CRLF files are valid input
    code, out, err = run(capsys, "fmt", "--check", spec)
    assert (code, out) == (1, "")
    assert "would reformat" in err
    assert run(capsys, "fmt", spec)[1] == "spec a = x > 0  # c\nspec b = y > 0\n"
    lf = write(tmp_path, "spec a = x > 0  # c\nspec b = y > 0\n", "lf.mtl")
    assert run(capsys, "fmt", "--check", lf)[0] == 0


def test_an_error_in_a_crlf_file_is_located_on_its_line(tmp_path, capsys):
    spec = write(tmp_path, "spec a = x > 0\r\nspec b = G y\r\n")
    code, _, err = run(capsys, "fmt", spec)
    assert code == 2
    assert err.startswith(f"{spec}:2:12: error: signal 'y' is a number")
    assert "\n    spec b = G y\n               ^" in err


@pytest.mark.parametrize("digits", ["١٢", "１２", "१२"])  # Arabic-Indic, full-width, Devanagari
def test_non_ascii_digits_are_not_numbers(digits):
    # was: Python's \d and float() read "x > ١٢" as x > 12
    with pytest.raises(SpecSyntaxError, match="ASCII digits 0-9") as caught:
        parse_specs(f"spec a = x > {digits}")
    assert (caught.value.line, caught.value.column) == (1, 14)


# ---------------------------------------------------------------------------- item 6


def doubling_lets(n: int) -> str:
    lines = ["let a0 = x > 0"] + [f"let a{i} = a{i - 1} & a{i - 1}" for i in range(1, n + 1)]
    lines += ["let e0 = x"] + [f"let e{i} = e{i - 1} + e{i - 1}" for i in range(1, n + 1)]
    lines += [
        f"spec s = G a{n}",
        f"spec t = G (a{n} -> y > 2)",  # violated at t = 0: explain walks the whole chain
        f"spec u = F (e{n} > 0)",
    ]
    return "\n".join(lines) + "\n"


@pytest.mark.timeout(60)  # was: 20 lets took 16 s, 30 hours (every pass walked the tree)
@pytest.mark.parametrize("n", [30, 60])
def test_doubling_lets_check_and_fmt_in_linear_time(tmp_path, trace_csv, capsys, n):
    spec = write(tmp_path, doubling_lets(n))
    for flags in ([], ["--json", "--explain"]):
        code, out, _ = run(capsys, "check", trace_csv, spec, *flags)
        assert code == 1
        assert "s" in out
    code, out, _ = run(capsys, "fmt", spec)
    assert (code, out) == (0, doubling_lets(n))


@pytest.mark.timeout(60)
def test_every_pass_over_a_shared_dag_is_linear():
    specs = parse_specs(doubling_lets(60))
    again = parse_specs(doubling_lets(60))  # equal, built independently: no shared nodes
    formula = specs["t"]
    assert formula == again["t"]
    assert hash(formula) == hash(again["t"])
    assert formula != specs["s"]
    assert ast.signals_of(formula) == {"x", "y"}
    assert formula.depth == 64
    text = format_formula(formula, max_length=50)
    assert text == "G (x > 0 & x > 0 & (x > 0 & x > 0) & (x > 0 & x >  ..."
    assert len(parse(doubling_lets(60), name="t").text) == DISPLAY_LIMIT + len(" ...")
    trace = Trace([0.0, 0.5, 1.0], {"x": [1.0, 2.0, 3.0], "y": [2.0, 3.0, -1.0]})
    spec = parse(doubling_lets(60), name="t")
    assert spec.robustness(trace) == -3.0  # at t = 1: max(-(x > 0), y > 2) = max(-3, -3)
    why = spec.explain(trace)
    assert why.witness.predicate in ("x > 0", "y > 2")
    assert len(why.chain) >= 60
    assert parse(doubling_lets(60), name="u").robustness(trace) == 3.0 * 2.0**60


@pytest.mark.timeout(60)  # was: 12 s at 18 levels, not built after 120 s at 30 (issue 27)
@pytest.mark.parametrize("n", [30, 60])
@pytest.mark.parametrize("batch", [None, 2])
def test_doubling_lets_stream_online_in_linear_time(n, batch):
    trace = Trace([0.0, 0.5, 1.0], {"x": [1.0, 2.0, 3.0], "y": [2.0, 3.0, -1.0]})
    for name in "stu":
        spec = parse(doubling_lets(n), name=name)
        monitor = spec.online(batch=batch)
        if not monitor._built:  # a lazy monitor builds its chunk engine when first used
            monitor._build_chunk_engine()
        assert len(monitor._nodes) == len(monitor.plan) <= n + 6  # one node per distinct one
        values = []
        for i, time in enumerate(trace.times):
            sample = {
                k: trace[k][i] if batch is None else np.full(batch, trace[k][i])
                for k in monitor.signals
            }
            values.append(monitor.update(float(time), **sample).robustness)
        values.append(monitor.finish().robustness)
        expected = spec.robustness_signal(trace)
        got = np.concatenate(values, axis=-1)
        np.testing.assert_array_equal(
            got, expected if batch is None else np.stack([expected] * batch)
        )


# ---------------------------------------------------------------------------- item 10


@pytest.mark.parametrize("bound", ["1e308", "2^1023", "exp(709)", "1.7976931348623157e308"])
@pytest.mark.parametrize("op", ["G", "F", "H", "O"])
def test_huge_interval_bounds_evaluate_like_unbounded_ones(op, bound):
    # was: OverflowError in the uniform-window code (bound / step overflows to inf)
    times = np.arange(40) * 0.05
    trace = Trace(times, {"x": np.sin(np.arange(40.0))})
    huge = parse(f"{op}[0, {bound}] (x > 0)")
    unbounded = parse(f"{op} (x > 0)")
    assert np.array_equal(huge.robustness_signal(trace), unbounded.robustness_signal(trace))
    assert np.array_equal(
        huge.robustness_signal(trace), reference.robustness_signal(huge.formula, trace)
    )


def test_a_tiny_time_step_does_not_overflow_the_window_code():
    times = np.arange(40) * 1e-310  # 1 / step overflows a float
    trace = Trace(times, {"x": np.sin(np.arange(40.0))})
    spec = parse("G[0, 1] (x > 0) & F[1e-309, 1e300] (x > 0)")
    assert np.array_equal(
        spec.robustness_signal(trace), reference.robustness_signal(spec.formula, trace)
    )


@pytest.mark.parametrize(
    ("text", "column", "message"),
    [
        ("x > 1e400", 14, "number 1e400 overflows a float"),
        ("x > 1e308 * 10", 14, "constant 1e+308 * 10 overflows a float"),
        ("G[0, 1e400] (x > 0)", 15, "number 1e400 overflows a float"),
        ("G[0, 1e308 * 10] (x > 0)", 15, "constant 1e+308 * 10 overflows a float"),
        ("x > 2^1024", 14, "constant 2 ^ 1024 overflows a float"),
        ("x > exp(710)", 14, "constant exp(710) overflows a float"),
    ],
)
def test_a_number_out_of_range_is_one_located_error(
    tmp_path, trace_csv, capsys, text, column, message
):
    # was: 1e400 silently became inf while 1e308 * 10 was an error
    spec = write(tmp_path, f"spec a = {text}\n")
    for argv in (["check", trace_csv, spec], ["fmt", spec]):
        code, out, err = run(capsys, *argv)
        assert (code, out) == (2, "")
        assert err.startswith(f"{spec}:1:{column}: error: {message}")


def test_inf_is_still_written_inf():
    assert parse_formula("G[0, inf] (x > 0)") == parse_formula("G (x > 0)")
    assert parse_formula("x > min(x, -inf)").right.args[1] == ast.Num(-math.inf)


# ---------------------------------------------------------------------------- item 13


@pytest.mark.parametrize(
    ("text", "where", "message"),
    [
        ("spec a = G x", "1:12", "signal 'x' is a number, but a formula is needed here"),
        ("spec a = G[5, 2] (x > 0)", "1:11", "empty interval [5, 2]"),
        ("spec a = sqr(x) > 0", "1:10", "unknown function 'sqr'; did you mean 'sqrt'?"),
        ("let p = x > 0\nspec a = p + 1 > 0", "2:10", "'p' is a formula, but a number"),
        ("spec a = x > 0\nspec a = x > 1", "2:6", "spec 'a' is defined twice"),
    ],
)
def test_fmt_rejects_what_check_rejects(tmp_path, trace_csv, capsys, text, where, message):
    # was: fmt only parsed, so it printed these and exited 0
    spec = write(tmp_path, text + "\n")
    for argv in (["check", trace_csv, spec], ["fmt", spec], ["fmt", "--check", spec]):
        code, out, err = run(capsys, *argv)
        assert (code, out) == (2, "")
        assert err.startswith(f"{spec}:{where}: error: {message}")


@pytest.mark.parametrize("text", ["G (x < inf)", "inf > x", "x == -inf", "F (x + 1 >= -inf)"])
def test_a_comparison_with_inf_is_a_located_spec_error(tmp_path, trace_csv, capsys, text):
    # was: exit 2 at evaluation time, located only in the trace ("<trace>")
    spec = write(tmp_path, f"spec a = {text}\n")
    code, _, err = run(capsys, "check", trace_csv, spec)
    assert code == 2
    column = 10 + (text.index("-inf") if "-inf" in text else text.index("inf"))
    assert err.startswith(f"{spec}:1:{column}: error: a comparison with ")
    assert "has an infinite robustness at every sample" in err


# ---------------------------------------------------------------------------- item 11


LIMIT = ast.MAX_DEPTH


def nested(kind: str, depth: int) -> str:
    """A formula of exactly ``depth`` levels (``x > 0`` is 2: Predicate over Signal/Num)."""
    if kind == "&":
        return " & ".join(f"x > {i}" for i in range(depth - 1))
    if kind == "U":
        return " U ".join(f"(x > {i})" for i in range(depth - 1))
    if kind in ("G", "F", "O"):
        return f"{kind} " * (depth - 2) + "(x > 0)"
    if kind == "!":
        return "!" * (depth - 2) + "(x > 0)"
    if kind == "+":
        return " + ".join(["x"] * (depth - 1)) + " > 0"
    if kind == "abs":
        return "abs(" * (depth - 2) + "x" + ")" * (depth - 2) + " > 0"
    raise ValueError(kind)


KINDS = ["&", "U", "G", "F", "!", "O", "+", "abs"]


@pytest.mark.parametrize("kind", KINDS)
def test_nesting_up_to_the_limit_works_everywhere(tmp_path, trace_csv, capsys, kind):
    # was: RecursionError (exit 3) from 350-450 levels; fmt never caught it
    text = nested(kind, LIMIT)
    assert parse_formula(text).depth == LIMIT
    spec = write(tmp_path, f"spec a = {text}\n")
    assert run(capsys, "check", trace_csv, spec, "--explain", "--json")[0] in (0, 1)
    code, out, _ = run(capsys, "fmt", spec)
    assert code == 0
    assert parse_formula(out.removeprefix("spec a = ")) == parse_formula(text)


@pytest.mark.parametrize("kind", KINDS)
def test_nesting_past_the_limit_is_a_located_error_everywhere(tmp_path, trace_csv, capsys, kind):
    spec = write(tmp_path, f"const c = 1\nspec a = {nested(kind, LIMIT + 1)}\n")
    for argv in (["check", trace_csv, spec], ["fmt", spec]):
        code, out, err = run(capsys, *argv)
        assert (code, out) == (2, "")
        assert err.startswith(
            f"{spec}:2:10: error: the formula nests {LIMIT + 1} levels deep; "
            f"at most {LIMIT} are supported"
        )


def test_depth_reached_through_lets_is_a_located_error(tmp_path, trace_csv, capsys):
    lines = ["let a0 = x > 0"] + [f"let a{i} = a{i - 1} & y > {i}" for i in range(1, 600)]
    spec = write(tmp_path, "\n".join([*lines, "spec s = G a599"]) + "\n")
    code, _, err = run(capsys, "check", trace_csv, spec)
    assert code == 2
    # a{k} nests k + 2 levels: a499 is the first let beyond the limit
    assert err.startswith(
        f"{spec}:500:12: error: with its let definitions inlined, the formula nests "
        f"{LIMIT + 1} levels deep; at most {LIMIT} are supported"
    )
    with pytest.raises(SpecSemanticError):
        parse_specs("\n".join([*lines[: LIMIT - 1], f"spec s = G a{LIMIT - 2}"]))
    assert parse_specs("\n".join([*lines[: LIMIT - 1], f"spec s = a{LIMIT - 2}"]))


def test_programmatic_formulas_of_any_depth_compile_print_and_compare():
    # the AST passes themselves are iterative; only text input is limited to MAX_DEPTH
    def deep():
        formula: ast.Formula = ast.Predicate(">", ast.Signal("x"), ast.Num(0.0))
        for i in range(3_000):
            formula = ast.Not(formula) if i % 2 else ast.Always(formula, ast.Interval(0, 1))
        return formula

    formula = deep()
    assert formula == deep()
    assert hash(formula) == hash(deep())
    assert ast.signals_of(formula) == {"x"}
    assert format_formula(formula, max_length=12) == "!G[0, 1] !G[ ..."
    trace = Trace([0.0, 0.5, 1.0], {"x": [1.0, -2.0, 3.0]})
    assert compile_formula(formula).robustness_signal(trace).shape == (3,)


def test_the_limit_is_an_error_not_a_crash_for_any_depth():
    with pytest.raises(SpecError, match="nests 5002 levels deep"):
        parse_specs("spec a = " + "!" * 5_000 + "(x > 0)")


def test_nodes_pickle_with_their_hash_recomputed_in_the_new_process(tmp_path):
    # the cached hash depends on PYTHONHASHSEED: an unpickled node must not carry the old one
    formula = parse_specs(doubling_lets(8))["t"]
    path = tmp_path / "formula.pickle"
    path.write_bytes(pickle.dumps(formula))
    script = (
        "import pickle, sys\n"
        "from mtlfalsify.syntax import parse_specs\n"
        "from tests.syntax.test_hardening import doubling_lets\n"
        "loaded = pickle.loads(open(sys.argv[1], 'rb').read())\n"
        "fresh = parse_specs(doubling_lets(8))['t']\n"
        "assert loaded == fresh and hash(loaded) == hash(fresh) and {loaded: 1}[fresh] == 1\n"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    subprocess.run([sys.executable, "-c", script, str(path)], check=True, env=env)
    assert pickle.loads(path.read_bytes()) == formula
