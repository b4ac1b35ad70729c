"""Signed Euclidean distance to convex sets: hand-computed cases, cross-checks, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mtlfalsify.errors import ConfigError
from mtlfalsify.semantics import sets
from mtlfalsify.semantics.sets import signed_distance, validate_region
from mtlfalsify.syntax.ast import Ball, Box, HalfSpace, Polytope

INF = math.inf
SQRT2 = math.sqrt(2.0)


def polytope(a: np.ndarray | list, b: np.ndarray | list) -> Polytope:
    return Polytope(A=tuple(tuple(map(float, row)) for row in a), b=tuple(map(float, b)))


def box_as_polytope(lo: list[float], hi: list[float]) -> Polytope:
    k = len(lo)
    rows, offsets = [], []
    for axis in range(k):
        if math.isfinite(hi[axis]):
            rows.append(np.eye(k)[axis])
            offsets.append(hi[axis])
        if math.isfinite(lo[axis]):
            rows.append(-np.eye(k)[axis])
            offsets.append(-lo[axis])
    return polytope(rows, offsets)


# --------------------------------------------------------------------------- boxes

UNIT_BOX = Box(lo=(0.0, 0.0), hi=(2.0, 1.0))


@pytest.mark.parametrize(
    ("point", "expected"),
    [
        ((1.0, 0.5), 0.5),  # centre: nearest faces y=0 and y=1
        ((0.25, 0.5), 0.25),  # nearest face x=0
        ((1.9, 0.6), 0.1),  # nearest face x=2
        ((0.0, 0.5), 0.0),  # on a face
        ((2.0, 1.0), 0.0),  # on a corner
        ((3.0, 0.5), -1.0),  # beside a face
        ((1.0, -0.5), -0.5),
        ((3.0, 2.0), -SQRT2),  # beyond a corner: norm of the per-axis excess
        ((-3.0, -4.0), -5.0),
    ],
)
def test_box_hand_computed(point: tuple[float, float], expected: float) -> None:
    assert signed_distance(UNIT_BOX, point) == pytest.approx(expected, abs=1e-15)


def test_box_boundary_is_positive_zero() -> None:
    values = signed_distance(UNIT_BOX, [[0.0, 0.5], [2.0, 1.0]])
    assert (values == 0.0).all()
    assert not np.signbit(values).any()


def test_box_with_infinite_bounds() -> None:
    strip = Box(lo=(-INF, 0.0), hi=(INF, 2.0))  # the issue's `unsafe` example
    got = signed_distance(strip, [[1e6, 0.5], [-5.0, 1.0], [0.0, 3.0], [7.0, -0.25]])
    np.testing.assert_allclose(got, [0.5, 1.0, -1.0, -0.25], rtol=0, atol=1e-15)
    half = Box(lo=(0.0,), hi=(INF,))
    np.testing.assert_allclose(signed_distance(half, [[3.0], [-2.0]]), [3.0, -2.0])


def test_box_whole_space_is_plus_infinity_inside() -> None:
    everything = Box(lo=(-INF, -INF), hi=(INF, INF))
    assert (signed_distance(everything, [[0.0, 0.0], [1e300, -1e300]]) == INF).all()


def test_degenerate_box_has_zero_inside_distance() -> None:
    segment = Box(lo=(0.0, 1.0), hi=(3.0, 1.0))
    np.testing.assert_allclose(signed_distance(segment, [[1.0, 1.0], [1.0, 3.0]]), [0.0, -2.0])


# --------------------------------------------------------------------------- half-spaces, balls


def test_halfspace_uses_the_unit_normal() -> None:
    region = HalfSpace(a=(3.0, 4.0), b=10.0)  # 3x + 4y <= 10, distance scaled by 1/5
    got = signed_distance(region, [[0.0, 0.0], [2.0, 1.0], [6.0, 8.0]])
    np.testing.assert_allclose(got, [2.0, 0.0, -8.0], atol=1e-15)


def test_halfspace_and_its_complement_are_negatives() -> None:
    rng = np.random.default_rng(3)
    points = rng.normal(size=(50, 3))
    inside = signed_distance(HalfSpace(a=(1.0, -2.0, 0.5), b=0.3), points)
    outside = signed_distance(HalfSpace(a=(-1.0, 2.0, -0.5), b=-0.3), points)
    np.testing.assert_allclose(inside, -outside, atol=1e-15)


def test_ball_hand_computed() -> None:
    ball = Ball(center=(1.0, 1.0), radius=2.0)
    got = signed_distance(ball, [[1.0, 1.0], [1.0, 2.0], [3.0, 1.0], [4.0, 5.0]])
    np.testing.assert_allclose(got, [2.0, 1.0, 0.0, -3.0], atol=1e-15)
    point = Ball(center=(0.0, 0.0, 0.0), radius=0.0)
    np.testing.assert_allclose(signed_distance(point, [[0.0, 0.0, 0.0], [1.0, 2.0, 2.0]]), [0, -3])


# --------------------------------------------------------------------------- polytopes

TRIANGLE = polytope([[-1, 0], [0, -1], [1, 1]], [0, 0, 2])  # x >= 0, y >= 0, x + y <= 2


@pytest.mark.parametrize(
    ("point", "expected"),
    [
        ((0.5, 0.5), 0.5),  # nearest legs
        ((1.0, 0.9), (2 - 1.9) / SQRT2),  # nearest hypotenuse
        ((1.0, 1.0), 0.0),  # on the hypotenuse
        ((0.0, 0.0), 0.0),  # on a vertex
        ((2.0, 2.0), -SQRT2),  # projects onto the middle of the hypotenuse
        ((-1.0, 1.0), -1.0),  # projects onto the leg x = 0
        ((-1.0, -1.0), -SQRT2),  # projects onto the vertex (0, 0)
        ((4.0, -1.0), -math.sqrt(5.0)),  # projects onto the vertex (2, 0)
    ],
)
def test_triangle_hand_computed(point: tuple[float, float], expected: float) -> None:
    assert signed_distance(TRIANGLE, point) == pytest.approx(expected, abs=1e-12)


def test_acute_wedge_needs_a_second_active_set() -> None:
    # Wedge of half-angle 30 degrees around the positive x-axis, apex at 0. The point violates
    # only the upper edge, but its projection onto that edge's line falls behind the apex.
    s, c = 0.5, math.sqrt(3.0) / 2.0
    wedge = polytope([[-s, c], [-s, -c]], [0.0, 0.0])
    assert signed_distance(wedge, (-2.0, 2.0)) == pytest.approx(-2.0 * SQRT2, abs=1e-12)
    # Projection onto the upper edge itself, at distance |row . y|.
    assert signed_distance(wedge, (-1.0, 2.0)) == pytest.approx(-(0.5 + 2 * c), abs=1e-12)


def test_pyramid_apex_with_dependent_active_rows() -> None:
    # Four side facets meet at the apex (0, 0, 1): more tight rows than dimensions.
    pyramid = polytope([[1, 0, 1], [-1, 0, 1], [0, 1, 1], [0, -1, 1], [0, 0, -1]], [1, 1, 1, 1, 0])
    got = signed_distance(pyramid, [[0.0, 0.0, 5.0], [0.0, 0.0, -2.0], [0.0, 0.0, 0.5]])
    np.testing.assert_allclose(got, [-4.0, -2.0, 0.5 / SQRT2], atol=1e-12)


def test_lower_dimensional_polytope() -> None:
    segment = polytope([[0, 1], [0, -1], [1, 0], [-1, 0]], [0, 0, 1, 0])  # y = 0, 0 <= x <= 1
    got = signed_distance(segment, [[0.5, 0.0], [0.5, 2.0], [3.0, -4.0], [-3.0, 4.0]])
    np.testing.assert_allclose(got, [0.0, -2.0, -math.hypot(2, 4), -5.0], atol=1e-12)


def test_halfspace_as_polytope_matches_halfspace() -> None:
    rng = np.random.default_rng(5)
    points = rng.normal(size=(200, 3)) * 4
    a, b = (1.0, -2.0, 0.5), 0.7
    np.testing.assert_allclose(
        signed_distance(polytope([a], [b]), points),
        signed_distance(HalfSpace(a=a, b=b), points),
        rtol=0,
        atol=1e-12,
    )


bounds = st.floats(-5, 5, allow_nan=False)


@st.composite
def boxes(draw: st.DrawFn) -> tuple[list[float], list[float]]:
    k = draw(st.integers(1, 4))
    lo, hi = [], []
    for _ in range(k):
        a, b = sorted((draw(bounds), draw(bounds)))
        lo.append(draw(st.sampled_from([a, a, -INF])))
        hi.append(draw(st.sampled_from([b, b, INF])))
    if all(math.isinf(v) for v in lo + hi):
        hi[0] = 1.0
    return lo, hi


@settings(max_examples=60, deadline=None)
@given(boxes(), st.integers(0, 2**32 - 1))
def test_box_as_polytope_matches_box(box: tuple[list[float], list[float]], seed: int) -> None:
    lo, hi = box
    points = np.random.default_rng(seed).normal(size=(64, len(lo))) * 6
    points[:4] = np.clip(points[:4], lo, hi)  # points on faces and corners, too
    np.testing.assert_allclose(
        signed_distance(box_as_polytope(lo, hi), points),
        signed_distance(Box(lo=tuple(lo), hi=tuple(hi)), points),
        rtol=0,
        atol=1e-9,
    )


def random_polytope(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    k = int(rng.integers(1, 5))
    m = int(rng.integers(1, 9))
    a = rng.normal(size=(m, k))
    b = rng.random(m) + 0.05  # contains 0, so never empty
    return a, b


def test_face_enumeration_and_active_sets_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(11)
    for _ in range(40):
        a, b = random_polytope(rng)
        region = polytope(a, b)
        points = rng.normal(size=(100, a.shape[1])) * 4
        fast = signed_distance(region, points)
        with monkeypatch.context() as patch:
            patch.setattr(sets, "_ACTIVE_SET_ROUNDS", 0)  # every point by face enumeration
            by_faces = signed_distance(region, points)
        np.testing.assert_allclose(fast, by_faces, rtol=0, atol=1e-9)


def test_polytope_outside_distance_matches_cvxpy() -> None:
    cp = pytest.importorskip("cvxpy")
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(25):
        a, b = random_polytope(rng)
        k = a.shape[1]
        points = rng.normal(size=(12, k)) * 4
        got = signed_distance(polytope(a, b), points)
        x, y = cp.Variable(k), cp.Parameter(k)
        problem = cp.Problem(cp.Minimize(cp.sum_squares(x - y)), [a @ x <= b])
        for point, value in zip(points, got, strict=True):
            if value >= 0:
                continue
            y.value = point
            problem.solve(solver=cp.CLARABEL)
            assert -value == pytest.approx(np.linalg.norm(x.value - point), abs=1e-6)
            checked += 1
    assert checked > 100


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_polytope_distance_is_one_lipschitz_and_signed(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a, b = random_polytope(rng)
    region = polytope(a, b)
    points = rng.normal(size=(40, a.shape[1])) * 3
    shifted = points + rng.normal(size=points.shape) * 0.5
    d0, d1 = signed_distance(region, points), signed_distance(region, shifted)
    assert (np.abs(d0 - d1) <= np.linalg.norm(points - shifted, axis=1) + 1e-9).all()
    inside = (points @ a.T <= b).all(axis=1)
    assert (d0[inside] >= 0).all()
    assert (d0[~inside] < 0).all()


# --------------------------------------------------------------------------- shapes, validation


@pytest.mark.parametrize(
    "region",
    [UNIT_BOX, HalfSpace(a=(1.0, 1.0), b=1.0), Ball(center=(0.0, 0.0), radius=1.0), TRIANGLE],
)
def test_batched_shapes(region: Box | HalfSpace | Ball | Polytope) -> None:
    points = np.random.default_rng(2).normal(size=(3, 5, 2)) * 3
    got = signed_distance(region, points)
    assert got.shape == (3, 5)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got[1], signed_distance(region, points[1]))
    assert signed_distance(region, points[1, 2]).shape == ()
    assert signed_distance(region, np.empty((0, 2))).shape == (0,)


def test_input_is_not_mutated_and_non_finite_points_give_nan() -> None:
    points = np.array([[1.0, 0.5], [np.nan, 0.0], [np.inf, 0.0], [3.0, 2.0]])
    before = points.copy()
    got = signed_distance(TRIANGLE, points)
    np.testing.assert_array_equal(points, before)
    assert np.isnan(got[1:3]).all()
    assert np.isfinite(got[[0, 3]]).all()


@pytest.mark.parametrize(
    ("region", "message"),
    [
        (polytope([[1, 0], [-1, 0]], [-1, -1]), "empty"),  # x <= -1 and x >= 1
        (polytope([[1, 0], [0, 0]], [1, 1]), "zero row"),
        (Polytope(A=(), b=()), "at least one row"),
        (Polytope(A=((1.0, 0.0), (1.0,)), b=(1.0, 1.0)), "rectangular"),
        (polytope([[1, 0]], [1, 2]), "b has 2"),
        (Polytope(A=((INF, 0.0),), b=(1.0,)), "finite"),
        (Box(lo=(0.0, 2.0), hi=(1.0, 1.0)), "empty"),
        (Box(lo=(INF,), hi=(INF,)), "empty"),
        (Box(lo=(0.0,), hi=(1.0, 2.0)), "entries"),
        (Box(lo=(), hi=()), "non-empty"),
        (HalfSpace(a=(0.0, 0.0), b=1.0), "zero vector"),
        (HalfSpace(a=(1.0,), b=math.nan), "finite"),
        (Ball(center=(0.0,), radius=-1.0), "radius"),
        (Ball(center=(0.0,), radius=INF), "radius"),
    ],
)
def test_malformed_regions_raise_config_error(region: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        validate_region(region)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=message):
        signed_distance(region, np.zeros(max(1, _dimension_guess(region))))  # type: ignore[arg-type]


def _dimension_guess(region: object) -> int:
    for name in ("lo", "a", "center"):
        if hasattr(region, name):
            return len(getattr(region, name))
    rows = getattr(region, "A", ())
    return len(rows[0]) if rows else 1


def test_dimension_mismatch_raises_config_error() -> None:
    assert validate_region(TRIANGLE) == 2
    with pytest.raises(ConfigError, match="last axis must have length 2"):
        signed_distance(TRIANGLE, np.zeros((4, 3)))
    with pytest.raises(ConfigError, match="last axis"):
        signed_distance(UNIT_BOX, 1.0)


def test_duplicate_and_redundant_rows_do_not_change_the_distance() -> None:
    # Row 0 twice (dependent violated rows), and a redundant row that never binds.
    plain = polytope([[1, 0], [-1, 0], [0, 1], [0, -1]], [1, 1, 1, 1])
    noisy = polytope([[1, 0], [1, 0], [-1, 0], [0, 1], [0, -1], [1, 1]], [1, 1, 1, 1, 1, 5])
    points = np.random.default_rng(9).normal(size=(300, 2)) * 3
    np.testing.assert_allclose(
        signed_distance(noisy, points), signed_distance(plain, points), rtol=0, atol=1e-12
    )


@pytest.mark.parametrize(
    "region",
    [
        UNIT_BOX,
        HalfSpace(a=(0.3, -1.7), b=0.2),
        Ball(center=(0.1, 0.2), radius=1.3),
        TRIANGLE,
        polytope(np.random.default_rng(4).normal(size=(7, 2)), np.full(7, 0.5)),
    ],
)
def test_a_point_gets_the_same_bits_alone_and_in_a_batch(
    region: Box | HalfSpace | Ball | Polytope,
) -> None:
    # Batched traces must give exactly the robustness of their rows (no BLAS-size rounding).
    points = np.random.default_rng(8).normal(size=(257, 2)) * 3
    batch = signed_distance(region, points)
    alone = np.array([signed_distance(region, point) for point in points])
    np.testing.assert_array_equal(batch, alone)
    np.testing.assert_array_equal(signed_distance(region, points.reshape(1, 257, 2))[0], batch)


def test_distances_do_not_overflow_or_underflow_in_the_squares():
    # the squares of 1e200 overflow and of 1e-200 underflow; the norm itself is representable
    import warnings

    from mtlfalsify.semantics.sets import row_norms

    d = np.array([[1e200, 0.0], [3e-200, 4e-200], [3.0, 4.0], [0.0, 0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning reaches the user
        norms = row_norms(d)
    assert norms[0] == 1e200
    assert norms[1] == pytest.approx(5e-200, rel=1e-15)
    assert norms[2] == 5.0
    assert norms[3] == 0.0
    # a point inside a ball of radius 1e308 was at distance -inf (norm overflowed)
    ball = Ball(center=(1e308,), radius=1e308)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert signed_distance(ball, np.array([[1.0]]))[0] == 0.0


def test_a_tiny_halfspace_normal_is_not_zero() -> None:
    # ||(1e-203, 0)|| squared underflows: np.linalg.norm said 0 (a "zero vector" error after
    # resolution had accepted the set); the unit normal is (1, 0) whatever the scale
    tiny = HalfSpace((1e-203, 0.0), 0.0)
    for point in [(1.0, 2.0), (-0.5, 3.0), (0.0, 0.0)]:
        assert signed_distance(tiny, point) == signed_distance(HalfSpace((1.0, 0.0), 0.0), point)


def test_a_row_scaled_far_below_its_offset_is_no_internal_error() -> None:
    # row (1.7e-33, 0) with b = 1 is x <= 5.9e32 after scaling: outside the polytope by less
    # than the tolerance on every row, the active-set guess was empty (an IndexError, exit 3)
    region = polytope([[1.7e-33, 0.0], [0.0, 1.0]], [1.0, 1.0])
    assert signed_distance(region, (1.0, 2.0)) == pytest.approx(-1.0, abs=1e-12)
    assert signed_distance(region, (0.5, 0.1)) == pytest.approx(0.9, abs=1e-12)


def test_nearly_parallel_rows_are_no_internal_error() -> None:
    # (0, 1) and (1e-10, 0.5) normalise to rows 2e-10 apart: independent for the rank test,
    # singular for the inversion (LinAlgError, exit 3); the face enumeration decides
    region = polytope([[0.0, 1.0], [1e-10, 0.5]], [0.0, 0.0])
    assert signed_distance(region, (0.0, 1.0)) == pytest.approx(-1.0, abs=1e-6)
    assert signed_distance(region, (0.0, -1.0)) == pytest.approx(1.0, abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(bounds, bounds), min_size=1, max_size=4),
    st.lists(st.integers(-900, 900), min_size=4, max_size=4),
    st.integers(0, 2**32 - 1),
)
def test_scaling_a_row_by_any_power_of_two_keeps_the_distance(rows, powers, seed) -> None:
    # {x : a x <= b} is {x : s a x <= s b} for s > 0: the engine normalises rows, so the
    # distance must not depend on s, down to rows of 1e-271 and up to 1e271
    a = np.array([row for row in rows if any(row)] or [(1.0, 0.0)])
    rng = np.random.default_rng(seed)
    point = rng.uniform(-3, 3, a.shape[1])
    b = a @ point + rng.uniform(-1, 1, a.shape[0])  # the point is near every face
    scale = np.ldexp(1.0, powers[: a.shape[0]])
    scaled_rows, scaled_b = a * scale[:, None], b * scale
    tiny = np.finfo(np.float64).tiny
    # a scaling is exact only while no nonzero entry becomes subnormal or 0 (or overflows):
    # the region itself would change
    for before, after in ((a, scaled_rows), (b, scaled_b)):
        moved = before != 0
        assume(np.all(np.abs(before[moved]) >= tiny))  # (a subnormal row: refused below)
        assume(np.all((np.abs(after[moved]) >= tiny) & np.isfinite(after[moved])))
    try:
        plain = signed_distance(polytope(a, b), point)
    except ConfigError:  # an empty polytope (rows that contradict): also when scaled
        with pytest.raises(ConfigError):
            signed_distance(polytope(scaled_rows, scaled_b), point)
        return
    scaled = signed_distance(polytope(scaled_rows, scaled_b), point)
    assert scaled == pytest.approx(plain, rel=1e-9, abs=1e-9)


def test_a_row_too_small_for_its_offset_is_a_located_error() -> None:
    # b / |a| overflows: the face {x : 2e-311 y <= -0.9} lies beyond the largest float
    with pytest.raises(ConfigError, match=r"polytope row 0: b / \|A row\| is not finite"):
        signed_distance(polytope([[0.0, 2.225073858507e-311]], [-0.918]), np.zeros(2))
