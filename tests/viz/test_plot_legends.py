"""The plots a user opens first explain themselves: arrow colours, panel titles, what a summary key means."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.quiver import Quiver, QuiverKey

from tactrl.data import flip_metrics
from tactrl.viz._cable import _coverage_figure, _marker_fields_figure, _reference_length
from tactrl.viz._page import _binder_figure, _tuft_figure


def _grid() -> np.ndarray:
    gx, gy = np.meshgrid(np.arange(13) * 1.5, np.arange(10) * 1.5)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def test_marker_field_arrow_colours_have_one_shared_scale_and_a_legend():
    rng = np.random.default_rng(0)
    fields = rng.normal(size=(3, 130, 2)) * np.array([0.05, 0.2, 0.6])[:, None, None]  # very different magnitudes
    fig = _marker_fields_figure(fields, _grid(), titles=["a", "b", "c"])
    quivers = [c for ax in fig.axes for c in ax.collections if isinstance(c, Quiver)]
    assert len(quivers) == 3
    top = np.linalg.norm(fields, axis=-1).max()
    # one colour scale for every panel, 0 .. the largest displacement shown (else a colour means different mm per panel)
    for q in quivers:
        assert q.norm.vmin == 0.0 and q.norm.vmax == pytest.approx(top)
    colourbars = [ax for ax in fig.axes if "displacement" in ax.get_ylabel()]
    assert len(colourbars) == 1 and "mm" in colourbars[0].get_ylabel()
    keys = [a for ax in fig.axes for a in ax.artists if isinstance(a, QuiverKey)]
    assert len(keys) == 1 and keys[0].U <= top and "mm" in keys[0].text.get_text()
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert any("rest" in t.get_text() for lg in legends for t in lg.get_texts())


@pytest.mark.parametrize("top, ref", [(1.23, 1.0), (0.37, 0.2), (0.6, 0.5), (0.0, 1.0), (float("nan"), 1.0)])
def test_reference_arrow_is_a_round_length_not_longer_than_the_largest(top, ref):
    assert _reference_length(top) == pytest.approx(ref)


def test_coverage_gripper_panel_has_a_title():
    rng = np.random.default_rng(1)
    d, a = rng.uniform(0.2, 0.32, 50), rng.uniform(-1, 1, 50)
    fig = _coverage_figure(d, a, 40 * (d - 0.18))
    panels = [ax for ax in fig.axes if ax.get_xlabel() == "x (cm)"]
    assert len(panels) == 1 and "gripper" in panels[0].get_title()


def _trace(pdc: np.ndarray) -> dict[str, np.ndarray]:
    t = pdc.shape[0]
    return {"t_s": np.arange(t) * 0.01, "pdc": pdc, "tuft": np.zeros((t, 2, 4)), "binder_mm": np.linspace(0, 2, t),
            "binder_yz_m": np.zeros((t, 3, 2)), "page_angle_deg": np.linspace(0, 170, t)}


def test_pdc_shift_and_jump_are_different_figures():
    # a slow ramp of 100 counts (1 count per 10 ms) with one 7-count step: the shift is ~107, the largest jump 7
    ramp = np.arange(101, dtype=float)
    ramp[60:] += 7.0
    pdc = np.stack([ramp, -0.5 * ramp], axis=1)
    m = flip_metrics(_trace(pdc), move_s=1.0)
    assert m["max_dpdc"] == pytest.approx(8.0)  # 1 (ramp) + 7 (step) between steps 59 and 60
    assert m["max_pdc_shift"] == pytest.approx(107.0)


def test_tuft_plot_labels_pdc_as_the_shift_and_names_the_summary_keys():
    fig = _tuft_figure({"warping": [_trace(np.zeros((20, 2)))]})
    pdc_axes = [ax for ax in fig.axes if "P_dc" in ax.get_ylabel()]
    assert len(pdc_axes) == 2
    for ax in pdc_axes:
        assert "shift" in ax.get_ylabel() and "max_pdc_shift" in ax.get_title()
    note = " ".join(t.get_text() for t in fig.texts)
    assert "max_pdc_shift" in note and "max_dpdc" in note and "10 ms jump" in note


def test_binder_plot_says_it_shows_the_net_offset_not_d_markers():
    fig = _binder_figure({"small": {"warping": [_trace(np.zeros((20, 2)))]}})
    assert "offset" in fig.axes[0].get_ylabel()
    assert "max_binder_mm" in fig._suptitle.get_text() and "binder_displacement_mm" in fig._suptitle.get_text()
