"""GelSight marker tracking on synthetic images rendered from known displacement fields (the sim GelSight's).

Error budget, measured on these renders (640 x 480, 4 px markers, 2 grey-level noise, shaded gel): mean
0.015 px, max 0.05 px over 20 frames of growing shear + twist + dilation. The bounds below (mean 0.05 px,
max 0.2 px) leave room for other noise draws; a centroid off by one pixel-locking step (0.5 px) fails them.
"""

from __future__ import annotations

import numpy as np
import pytest

from tactrl.sensors import (
    GelSightModel, MarkerTracker, TrackerParams, TrackingError, grid_positions_px, render_markers,
)

MEAN_PX, MAX_PX = 0.05, 0.2


def sim_fields(n: int = 12) -> np.ndarray:
    """``[n, 130, 2]`` mm: the sim GelSight's field under growing shear, twist and indentation."""
    g = GelSightModel()
    k = np.arange(1, n + 1)[:, None]
    return g.field(np.hstack([0.05 * k, -0.03 * k]), 0.006 * k[:, 0], 0.75 + 0.02 * k[:, 0])


def test_tracked_field_matches_the_rendered_one_to_subpixel_accuracy():
    p = TrackerParams()
    rng = np.random.default_rng(7)
    tracker = MarkerTracker(p)
    ref = tracker.set_reference(render_markers(grid_positions_px(p), rng=rng))
    assert np.abs(ref - grid_positions_px(p)).max() < MAX_PX  # row-major order, like marker_grid_mm
    errors = []
    fields = sim_fields()
    assert np.abs(fields).max() * p.px_per_mm > 0.5 * p.spacing_px  # beyond half the marker spacing in the end
    for f in fields:
        disp, lost = tracker.track(render_markers(grid_positions_px(p, displacement_mm=f), rng=rng))
        assert not lost.any()
        errors.append(np.linalg.norm((disp - f) * p.px_per_mm, axis=-1))
    errors = np.array(errors)
    assert errors.mean() < MEAN_PX and errors.max() < MAX_PX, (errors.mean(), errors.max())


def test_when_a_marker_is_lost_expect_its_flag_its_last_value_held_and_it_found_again():
    p = TrackerParams()
    tracker = MarkerTracker(p)
    tracker.set_reference(render_markers(grid_positions_px(p)))
    f1, f2, f3 = sim_fields(3)
    pos = grid_positions_px(p, displacement_mm=f1)
    d1, _ = tracker.track(render_markers(pos))
    occluded = np.delete(grid_positions_px(p, displacement_mm=f2), 40, axis=0)  # marker 40 gone (dirt, glare)
    d2, lost = tracker.track(render_markers(occluded))
    assert lost.sum() == 1 and lost[40]
    assert np.array_equal(d2[40], d1[40])  # held
    others = np.delete(np.arange(130), 40)
    assert np.abs(d2[others] - f2[others]).max() * p.px_per_mm < MAX_PX  # the neighbours are not confused
    d3, lost = tracker.track(render_markers(grid_positions_px(p, displacement_mm=f3)))
    assert not lost.any() and np.linalg.norm(d3[40] - f3[40]) * p.px_per_mm < MAX_PX


def test_when_the_frame_is_black_or_missing_expect_a_tracking_error_naming_why():
    p = TrackerParams()
    tracker = MarkerTracker(p)
    tracker.set_reference(render_markers(grid_positions_px(p)))
    with pytest.raises(TrackingError, match="black") as err:
        tracker.track(np.zeros((480, 640), np.uint8))
    assert err.value.reason == "black"
    with pytest.raises(TrackingError, match="no camera frame") as err:
        tracker.track(None)
    assert err.value.reason == "missing"
    with pytest.raises(TrackingError, match="black"):  # saturated: no contrast
        tracker.track(np.full((480, 640, 3), 255, np.uint8))


def test_when_the_reference_frame_lacks_markers_expect_an_error_with_the_count():
    p = TrackerParams()
    pts = grid_positions_px(p)[:-3]
    with pytest.raises(TrackingError, match="found 127 markers, expected 10 x 13"):
        MarkerTracker(p).set_reference(render_markers(pts))


def test_colour_frames_and_other_grids_are_tracked_too():
    p = TrackerParams(rows=6, cols=8, spacing_mm=2.0, px_per_mm=20.0)
    tracker = MarkerTracker(p)
    grey = render_markers(grid_positions_px(p))
    tracker.set_reference(np.repeat(grey[..., None], 3, axis=2))  # BGR
    shift = np.tile([0.1, -0.05], (48, 1))
    disp, lost = tracker.track(render_markers(grid_positions_px(p, displacement_mm=shift)))
    assert not lost.any() and np.abs(disp - shift).max() * p.px_per_mm < MAX_PX


@pytest.mark.parametrize("field,value", [("px_per_mm", 0.0), ("threshold", float("nan")), ("rows", 0)])
def test_when_tracker_parameters_are_invalid_expect_an_error_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"TrackerParams.{field}"):
        TrackerParams(**{field: value})
