"""The buckets of ViZDoom perception tokens by what the 80x80 frame can show (envs/vizdoom_visibility.py)."""

from __future__ import annotations

import pytest

from plans_py.envs.vizdoom import SCREEN_CENTRE, Label, perceive
from plans_py.envs.vizdoom_visibility import (
    EDGE,
    FAINT,
    NO_BOX,
    PLAIN,
    SMALL,
    Visibility,
    box_margin,
    token_buckets,
    visibility,
)

CX, CY = SCREEN_CENTRE


def around_centre(left: int, right: int, top: int, bottom: int, name: str = "Demon", pixels: int = 100) -> Label:
    """A box whose edges lie `left` columns left of the centre, `right` right of it, and so on."""
    return Label(name, CX - left, CY - top, left + right, top + bottom, pixels)


@pytest.mark.parametrize("left, right, top, bottom", [(1, 1, 1, 1), (0, 5, 5, 5), (5, 0, 5, 5), (9, 9, 0, 9),
                                                      (3, 7, 2, 1), (-2, 8, 4, 4), (4, 4, 4, -1)])
def test_the_margin_is_positive_exactly_when_perceive_counts_the_centre_inside(left, right, top, bottom):
    label = around_centre(left, right, top, bottom)
    assert (box_margin(label) > 0) == perceive([label])[3]
    assert box_margin(label) == min(left, right, top, bottom)


def test_visibility_sums_pixels_per_class_and_takes_the_box_nearest_to_flipping_the_token():
    labels = [around_centre(3, 3, 3, 3, pixels=40), around_centre(-6, 9, 2, 2, pixels=5),
              Label("DeadDemon", 0, 0, 160, 120, 500), around_centre(-2, 9, 9, 9, "Revenant", pixels=1)]
    state = visibility(labels)
    assert state.pixels == (45, 0, 1)  # the dead demon counts for nothing, as in perceive
    assert state.margins == (3, NO_BOX, -2)


@pytest.mark.parametrize("pixels, bucket", [(0, PLAIN), (1, FAINT), (2, FAINT), (3, SMALL), (12, SMALL), (13, PLAIN)])
def test_istHERE_buckets_by_drawn_pixels(pixels, bucket):
    assert token_buckets(Visibility((pixels, 0, 0), (NO_BOX,) * 3))[0] == bucket


@pytest.mark.parametrize("margin, bucket", [(NO_BOX, PLAIN), (-3, SMALL), (-1, EDGE), (0, EDGE), (1, EDGE),
                                            (2, SMALL), (4, SMALL), (5, PLAIN), (-9, PLAIN)])
def test_intarget_buckets_by_the_margin_of_the_box_edge(margin, bucket):
    assert token_buckets(Visibility((50, 0, 0), (margin, NO_BOX, NO_BOX)))[3] == bucket


def test_a_visibility_needs_one_figure_per_monster():
    with pytest.raises(ValueError, match="3 pixel counts"):
        Visibility((1, 2), (None, None, None))


def test_the_ceiling_benchmark_measures_calibration_error_per_confidence_bin(monkeypatch):
    from pathlib import Path

    import numpy as np

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from vizdoom_ceiling import expected_calibration_error

    assert expected_calibration_error(np.array([1.0, 1.0]), np.array([True, True])) == 0.0
    # Half the tokens at 0.9 confidence are right: |0.5 - 0.9| over all of them.
    assert expected_calibration_error(np.array([0.9, 0.9]), np.array([True, False])) == pytest.approx(0.4)
    # Two bins: 0.95 (all right: 0.05 off) and 0.55 (none right: 0.55 off), half the tokens each.
    value = expected_calibration_error(np.array([0.95, 0.95, 0.55, 0.55]), np.array([True, True, False, False]))
    assert value == pytest.approx(0.5 * 0.05 + 0.5 * 0.55)
