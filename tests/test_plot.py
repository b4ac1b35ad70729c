"""Figures of traces and robustness: panels, shading, violation mark, safe saving."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from mtlfalsify.errors import ConfigError, MissingDependencyError, TraceError
from mtlfalsify.plot import (
    NEGATIVE_LABEL,
    ROBUSTNESS_LABEL,
    VIOLATION_LABEL,
    ZERO_LABEL,
    plot_robustness,
    save_figure,
)
from mtlfalsify.trace import Trace

pytest.importorskip("matplotlib")

TIMES = np.arange(6.0) * 0.5
TRACE = Trace(TIMES, {"gap": [3.0, 2.0, 1.0, -0.5, 0.5, 2.0], "v_ego": [1.0] * 6})
RHO = np.array([3.0, 2.0, 1.0, -0.5, 0.5, 2.0])


def lines_by_label(axes: object) -> dict[str, object]:
    return {line.get_label(): line for line in axes.lines}  # type: ignore[attr-defined]


def test_two_panels_with_signals_and_robustness() -> None:
    fig = plot_robustness(TRACE, RHO, title="G (gap > 0)")
    top, bottom = fig.axes
    assert fig.get_suptitle() == "G (gap > 0)"
    top_lines = lines_by_label(top)
    np.testing.assert_array_equal(top_lines["gap"].get_xdata(), TIMES)
    np.testing.assert_array_equal(top_lines["gap"].get_ydata(), TRACE["gap"])
    assert "v_ego" in top_lines
    bottom_lines = lines_by_label(bottom)
    np.testing.assert_array_equal(bottom_lines[ROBUSTNESS_LABEL].get_ydata(), RHO)
    assert list(bottom_lines[ZERO_LABEL].get_ydata()) == [0.0, 0.0]
    assert bottom.get_shared_x_axes().joined(top, bottom)


def test_negative_stretch_is_shaded_and_first_violation_marked() -> None:
    fig = plot_robustness(TRACE, RHO)
    top, bottom = fig.axes
    shading = [c for c in bottom.collections if c.get_label() == NEGATIVE_LABEL]
    assert len(shading) == 1
    # The shaded polygon lies below zero, around the sample at t = 1.5.
    vertices = shading[0].get_paths()[0].vertices
    assert vertices[:, 1].max() <= 1e-12
    assert vertices[:, 1].min() == pytest.approx(-0.5)
    assert 1.0 < vertices[:, 0].min() < 1.5 < vertices[:, 0].max() < 2.0
    for axes in (top, bottom):
        mark = lines_by_label(axes)[VIOLATION_LABEL]
        assert list(mark.get_xdata()) == [1.5, 1.5]
    markers = [line for line in bottom.lines if line.get_marker() == "o"]
    assert len(markers) == 1
    assert (list(markers[0].get_xdata()), list(markers[0].get_ydata())) == ([1.5], [-0.5])


def test_satisfied_trace_has_no_shading_or_mark() -> None:
    fig = plot_robustness(TRACE, np.abs(RHO) + 0.1)
    _, bottom = fig.axes
    assert not bottom.collections
    assert all(VIOLATION_LABEL not in lines_by_label(axes) for axes in fig.axes)


def test_explicit_violation_time_and_signal_subset() -> None:
    fig = plot_robustness(TRACE, RHO, signals=["v_ego"], violation_time=0.5)
    top, bottom = fig.axes
    assert set(lines_by_label(top)) == {"v_ego", VIOLATION_LABEL}
    assert list(lines_by_label(bottom)[VIOLATION_LABEL].get_xdata()) == [0.5, 0.5]


def test_infinite_robustness_is_left_out_of_the_curve() -> None:
    rho = np.array([np.inf, 1.0, -np.inf, -1.0, 2.0, np.inf])
    fig = plot_robustness(TRACE, rho)
    curve = lines_by_label(fig.axes[1])[ROBUSTNESS_LABEL].get_ydata()
    assert np.isnan(curve[[0, 2, 5]]).all()
    np.testing.assert_array_equal(curve[[1, 3, 4]], [1.0, -1.0, 2.0])


def test_invalid_inputs() -> None:
    batch = Trace(TIMES, {"gap": np.ones((2, 6))})
    with pytest.raises(TraceError, match="unbatched"):
        plot_robustness(batch, np.ones((2, 6)))
    with pytest.raises(ConfigError, match=r"shape \(6,\)"):
        plot_robustness(TRACE, RHO[:4])
    with pytest.raises(TraceError, match="did you mean 'gap'"):
        plot_robustness(TRACE, RHO, signals=["gapp"])
    with pytest.raises(ConfigError, match="no signals"):
        plot_robustness(TRACE, RHO, signals=[])
    with pytest.raises(ConfigError, match="finite"):
        plot_robustness(TRACE, RHO, violation_time=float("nan"))


def test_missing_matplotlib_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(MissingDependencyError, match=r"mtlfalsify\[plot\]"):
        plot_robustness(TRACE, RHO)


def test_save_writes_png_and_refuses_to_overwrite(tmp_path: Path) -> None:
    fig = plot_robustness(TRACE, RHO)
    target = tmp_path / "out.png"
    assert save_figure(fig, target) == target
    first = target.read_bytes()
    assert first.startswith(b"\x89PNG\r\n\x1a\n")
    target.write_bytes(b"keep me")
    with pytest.raises(ConfigError, match="already exists"):
        save_figure(fig, target)
    assert target.read_bytes() == b"keep me"
    save_figure(fig, target, force=True)
    assert target.read_bytes().startswith(b"\x89PNG")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]  # no temp files left


def test_save_other_formats_and_bad_paths(tmp_path: Path) -> None:
    fig = plot_robustness(TRACE, RHO)
    assert save_figure(fig, tmp_path / "out.svg").read_text().lstrip().startswith("<?xml")
    with pytest.raises(ConfigError, match=r"\.png"):
        save_figure(fig, tmp_path / "out.xyz")
    with pytest.raises(ConfigError, match="does not exist"):
        save_figure(fig, tmp_path / "missing" / "out.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.svg"]
