"""The plan (issue 27): one lowering, linear in the distinct sub-formulas, for every engine.

Every engine that builds from the plan builds one node per plan node, so a DAG of doubling
``let``s (``let dd{i} = dd{i-1} & dd{i-1}``: 2^60 tree nodes, 62 distinct ones) builds in
linear time and evaluates like the reference engine (on the equal formula without the
doubling: ``a & a`` is ``a``); every kind of the operator table has a kernel in every engine
that runs it all, and an engine without a kernel refuses at build time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mtlfalsify import Trace, parse
from mtlfalsify.online import OnlineMonitor, compile, compiled, fast
from mtlfalsify.semantics import plan as plan_module
from mtlfalsify.semantics import reference, robustness
from mtlfalsify.semantics.plan import OPS, SUGAR, UnsupportedKind, kernels_for, lower
from mtlfalsify.syntax import ast

#: Formulas over the doubling ``dd{n}``; ``{d}`` is where it goes.
SHAPES = [
    "G {d}",
    "G[0, 2] {d}",
    "F[1, 2] {d}",
    "H[0, 1] {d}",
    "O {d}",
    "{d} U[0, 2] (y > 1)",
    "{d} S[0, 2] (y > 1)",
    "G[0, 1] ({d} -> F[0, 1] !(y <= 1))",
    "({d} <-> y > 2) | !{d}",
    "prev({d}) | next(y > 1)",
    "G[0, 1] rise({d}) & fall(y > 1)",
    "next({d}) U[0, 2] next(next(y > 1))",
]

TRACE = Trace(
    [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0],
    {"x": [1.0, 2.0, -1.0, 3.0, 0.5, 2.0, -2.0], "y": [2.0, 3.0, -1.0, 1.0, 4.0, 0.0, 2.0]},
)


def doubling(n: int, shape: str) -> ast.Formula:
    lines = ["let dd0 = x > 0"] + [f"let dd{i} = dd{i - 1} & dd{i - 1}" for i in range(1, n + 1)]
    return parse("\n".join([*lines, f"spec s = {shape.format(d=f'dd{n}')}"]), name="s").formula


def undoubled(shape: str) -> ast.Formula:
    """The same formula without the doubling (``a & a`` is ``a``), for the reference engine."""
    return parse(f"spec s = {shape.format(d='x > 0')}").formula


def distinct(formula: ast.Formula) -> int:
    """The distinct sub-formulas (``!(a <= b)`` fused with ``a > b``, rise and fall by their
    definitions), counted by hand."""
    seen: set[ast.Formula] = set()
    pending = [formula]
    while pending:
        node = pending.pop()
        if isinstance(node, ast.Rise):  # phi & prev(!phi), written out by hand
            node = ast.And(node.child, ast.Prev(ast.Not(node.child)))
        elif isinstance(node, ast.Fall):  # !phi & prev(phi)
            node = ast.And(ast.Not(node.child), ast.Prev(node.child))
        if isinstance(node, ast.Not) and isinstance(node.child, ast.Predicate):
            child = node.child
            node = ast.Predicate(plan_module.FLIPPED[child.op], child.left, child.right)
        if node in seen:
            continue
        seen.add(node)
        pending.extend(c for c in ast.children(node) if isinstance(c, ast.FORMULA_TYPES))
    return len(seen)


def online_values(monitor: OnlineMonitor, trace: Trace) -> np.ndarray:
    values = []
    for i, time in enumerate(trace.times):
        out = monitor.update(float(time), **{n: trace[n][..., i] for n in trace.names})
        values.append(out.robustness)
    values.append(monitor.finish().robustness)
    return np.concatenate(values, axis=-1)


def built_nodes(engine) -> int:
    """How many nodes a per-sample engine built (compiled: its node table)."""
    return len(engine._kinds) if engine.compiled else len(engine.nodes)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("n", [30, 60])
@pytest.mark.parametrize("shape", SHAPES)
def test_every_engine_builds_a_doubling_dag_once_per_distinct_node(shape, n):
    formula = doubling(n, shape)
    plan = lower(formula)
    assert len(plan) == distinct(formula) <= n + 12
    expected = reference.robustness_signal(undoubled(shape), TRACE)
    offline = robustness.compile_formula(formula)
    assert len(offline._program) == len(plan)
    np.testing.assert_array_equal(offline.robustness_signal(TRACE), expected)
    monitor = OnlineMonitor(formula)
    if not monitor._built:  # a lazy monitor builds its chunk engine when first used
        monitor._build_chunk_engine()
    assert len(monitor._nodes) == len(plan)
    if monitor._fast is not None:
        assert built_nodes(monitor._fast) == len(plan)
    np.testing.assert_array_equal(online_values(monitor, TRACE), expected)
    chunked = OnlineMonitor(formula, block=3)
    np.testing.assert_array_equal(online_values(chunked, TRACE), expected)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("n", [30, 60])
@pytest.mark.parametrize("shape", SHAPES)
def test_the_per_sample_engines_build_a_doubling_dag_once_per_distinct_node(shape, n):
    formula = doubling(n, shape)
    plan = lower(formula)
    expected = reference.robustness_signal(undoubled(shape), TRACE)
    engines = [fast.build(plan, 2, "strict", True), fast.build(plan, 1, "strict", False)]
    engines.append(compiled.build(plan, "strict"))
    for engine in engines:
        if engine is not None:
            assert built_nodes(engine) == len(plan)
    batched = OnlineMonitor(formula, batch=3)
    stacked = Trace(TRACE.times, {k: np.stack([TRACE[k]] * 3) for k in TRACE.names})
    np.testing.assert_array_equal(online_values(batched, stacked), np.stack([expected] * 3))


@pytest.mark.timeout(120)
@pytest.mark.parametrize("n", [30, 60])
@pytest.mark.parametrize("shape", SHAPES)
def test_torch_builds_a_doubling_dag_once_per_distinct_node(shape, n):
    pytest.importorskip("torch")
    from mtlfalsify.torch import TorchMonitor

    formula = doubling(n, shape)
    expected = reference.robustness_signal(undoubled(shape), TRACE)
    monitor = TorchMonitor(formula)
    assert len(monitor._program) == len(lower(formula))
    np.testing.assert_array_equal(monitor.robustness_signal(TRACE).numpy(), expected)


def test_the_plan_is_topological_memoised_and_fuses_negated_comparisons():
    x_le_1 = ast.Predicate("<=", ast.Signal("x"), ast.Num(1.0))
    x_gt_1 = ast.Predicate(">", ast.Signal("x"), ast.Num(1.0))
    shared = ast.Always(ast.Not(x_le_1), ast.Interval(0.0, 2.0))
    formula = ast.And(ast.Or(shared, x_gt_1), ast.Until(shared, ast.Not(x_le_1), ast.Interval()))
    plan = lower(formula)
    assert [node.kind for node in plan.nodes] == ["predicate", "always", "or", "until", "and"]
    assert plan.nodes[0].formula == x_gt_1
    assert plan.index[ast.Not(x_le_1)] == plan.index[x_gt_1] == 0
    assert plan.fused == {x_le_1: ast.Not(x_le_1)}
    for k, node in enumerate(plan.nodes):
        assert all(c < k for c in node.children)
    assert plan.horizon == math.inf
    assert not plan.reads_past
    assert plan.nodes[1].window == (-1e-9, 2.0 + 1e-9)
    assert plan.nodes[1].horizon == 2.0


def test_horizon_and_past_follow_the_operator_table():
    plan = lower(parse("spec s = H[0, 5] (F[0, 2] (x > 0)) | G[1, 3] (y > 0)").formula)
    assert plan.horizon == 3.0
    assert plan.reads_past
    assert lower(parse("spec s = G[0, 2] (x > 0) U[0, 4] (y > 0)").formula).horizon == 6.0


def test_a_deep_formula_lowers_without_recursion():
    formula: ast.Formula = ast.Predicate(">", ast.Signal("x"), ast.Num(0.0))
    for i in range(5_000):
        formula = ast.Not(formula) if i % 2 else ast.Always(formula, ast.Interval(0, 1))
    assert len(lower(formula)) == 5_001


# ---------------------------------------------------------------------------- the table


def test_the_operator_table_covers_every_formula_type():
    # rise and fall are lowered to their definitions (and, not, prev): no kind of their own
    assert {op.node_type for op in OPS.values()} == set(ast.FORMULA_TYPES) - set(SUGAR)
    for op in OPS.values():
        assert len(op.polarity) == op.arity
        assert (op.temporal is None) == (op.reduce is None)
    temporal = {op.node_type for op in OPS.values() if op.temporal} | set(SUGAR)
    assert set(ast.TEMPORAL_OPERATORS) == temporal
    assert {op.node_type for op in OPS.values() if op.reduce in ("min", "max")} == set(
        ast.WINDOW_OPERATORS
    )
    assert {op.node_type for op in OPS.values() if op.reduce == "until"} == set(ast.UNTIL_OPERATORS)


#: Engines that run every kind (the online chunk engine is the monitor's fallback).
COMPLETE = {
    "numpy": robustness._KERNELS,
    "online chunk": compile.KERNELS,
}
#: The per-sample engines and the kinds each hands to the next engine (compiled -> per-sample
#: -> chunk) at build time: ``kernels_for`` refuses, ``build`` returns None.
PARTIAL = {"per-sample": fast.KERNELS, "compiled": compiled.KERNELS}
HANDED_OVER = {"per-sample": {"since"}, "compiled": {"inset", "historically", "once", "since"}}


@pytest.mark.parametrize("engine", sorted(COMPLETE))
def test_every_kind_has_a_kernel_in_every_complete_engine(engine):
    assert set(COMPLETE[engine]) == set(OPS)


@pytest.mark.parametrize("engine", sorted(PARTIAL))
def test_the_per_sample_engines_hand_over_exactly_their_missing_kinds(engine):
    assert set(PARTIAL[engine]) == set(OPS) - HANDED_OVER[engine]
    assert {"prev", "next"} <= set(PARTIAL[engine])


@pytest.mark.parametrize("text", ["prev(x > 0)", "rise(x > 0)", "fall(x > 0) | y > 0"])
@pytest.mark.parametrize("rows", [None, 2])
def test_prev_rise_fall_run_per_sample_compiled_for_one_stream(text, rows):
    plan = lower(parse(f"spec s = {text}").formula)
    assert "prev" in plan.kinds()
    assert not plan.kinds() & {"rise", "fall"}
    monitor = OnlineMonitor(plan.formula, batch=rows)
    engine = compiled.CompiledEngine if rows is None else fast.Engine
    assert isinstance(monitor._fast, engine)
    if rows is not None:
        return  # (the batched differential tests compare the values)
    out = [monitor.update_many(TRACE.times, {"x": TRACE["x"], "y": TRACE["y"]}).robustness]
    out.append(monitor.finish().robustness)
    expected = reference.robustness_signal(plan.formula, TRACE)
    np.testing.assert_array_equal(np.concatenate(out, axis=-1), expected)


def test_rise_and_fall_share_the_plan_node_of_their_definition():
    spec = parse("spec s = rise(x > 0) | (x > 0 & prev(!(x > 0)))")
    plan = lower(spec.formula)
    assert plan.index[spec.formula.left] == plan.index[spec.formula.right]
    assert plan.horizon == 0.0
    assert plan.reads_past


@pytest.mark.parametrize(
    ("text", "horizon"),
    [
        ("next(x > 0)", 0.0),  # sample i + 1 is the first sample later than t_i
        ("G[0, 2] next(x > 0)", 2.0),  # the last sample of a window reads the one past it
        ("next(H[0, 2] (x > 0) & prev(y > 0))", 0.0),  # the operand is final on arrival
        ("H[0, 2] next(x > 0)", 0.0),
        ("next(next(x > 0))", math.inf),  # waits for the sample after the next one
        ("next(G[0, 0] (x > 0))", math.inf),  # likewise (G[0, 0] waits for a later sample)
        ("next(F[0, 2] (x > 0))", math.inf),  # how late sample i + 1 comes is unknown
    ],
)
def test_the_horizon_of_next(text, horizon):
    assert lower(parse(f"spec s = {text}").formula).horizon == horizon


@pytest.mark.parametrize("until", ["strict", "non-strict", "inclusive"])
def test_the_inclusive_until_is_one_rewrite_of_the_plan(until):
    spec = parse("spec s = (x > 0) U[0, 2] (y > 1) | (x > 0) S (y > 1)")
    plan = lower(spec.formula, until)
    temporal = [node for node in plan.nodes if node.kind in ("until", "since")]
    assert {node.until for node in temporal} == {"strict" if until == "strict" else "non-strict"}
    for node in temporal:
        phi, psi = (plan.nodes[c].formula for c in node.children)
        right = node.formula.right
        assert psi == (ast.And(right, phi) if until == "inclusive" else right)
    assert all(node.until is None for node in plan.nodes if node not in temporal)
    assert plan.until == until
    with pytest.raises(ValueError, match="a plan lowered for until="):
        robustness.compile_formula(plan, until="strict" if until != "strict" else "inclusive")


def test_every_kind_has_a_torch_kernel():
    pytest.importorskip("torch")
    from mtlfalsify.torch import monitor as torch_monitor

    assert set(torch_monitor._KERNELS) == set(OPS)


def test_a_kind_without_a_kernel_is_refused_at_build_time():
    plan = lower(parse("spec s = (x > 0) S (y > 0)").formula)
    message = "the toy engine has no kernel for the operator 'since'"
    with pytest.raises(UnsupportedKind, match=message):
        kernels_for(plan, {k: None for k in OPS if k != "since"}, "toy")
    # the per-sample engines refuse it and the monitor takes the chunk path instead
    assert fast.build(plan, 1, "strict", False) is None
    assert compiled.build(plan, "strict") is None
    assert OnlineMonitor(plan.formula)._fast is None


def test_spec_online_lowers_the_formula_once(monkeypatch):
    calls: list[str] = []
    real = plan_module.lower

    def counting(formula, until="strict"):
        calls.append(until)
        return real(formula, until)

    monkeypatch.setattr(plan_module, "lower", counting)
    spec = parse("spec s = G[0, 1] ((x > 0) U (y > 0))")
    spec.online()
    assert calls == ["strict"]  # the offline monitor's plan is the online monitor's
    spec.online(batch=2)
    assert calls == ["strict"]  # (compiled once per spec)
    spec.online(until="inclusive")
    assert calls == ["strict", "inclusive"]
