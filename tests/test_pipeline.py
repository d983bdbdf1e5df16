"""The pipeline's perception step: the head's angles at each frame's exposure."""

from __future__ import annotations

import pytest

from robotd.pipeline import head_at_exposure


def test_the_head_is_taken_where_it_was_when_the_frame_was_exposed() -> None:
    # a sweep at 120 deg/s: 12 deg at the last tick (t = 1.0), 24 deg now (t = 1.1)
    last = (1.0, 12.0, -20.0)
    assert head_at_exposure(last, 1.05, 1.1, 24.0, -10.0) == pytest.approx((18.0, -15.0))
    assert head_at_exposure(last, 1.033, 1.1, 24.0, -20.0)[0] == pytest.approx(15.96)


def test_frames_outside_the_two_readings_take_the_nearest() -> None:
    last = (1.0, 12.0, -20.0)
    assert head_at_exposure(last, 0.9, 1.1, 24.0, -20.0) == (12.0, -20.0)  # older than last
    assert head_at_exposure(last, 1.1, 1.1, 24.0, -20.0) == (24.0, -20.0)  # exposed now
    assert head_at_exposure(last, 1.2, 1.1, 24.0, -20.0) == (24.0, -20.0)  # stamped ahead
    assert head_at_exposure(None, 1.05, 1.1, 24.0, -20.0) == (24.0, -20.0)  # first tick
    assert head_at_exposure((1.1, 0.0, 0.0), 1.05, 1.1, 24.0, -20.0) == (24.0, -20.0)
