"""The grid Bayesian filters and the logical sensors' outputs, on made-up measurements."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from robotd.config import FilterConfig
from robotd.hal.camera_model import PinholeCamera
from robotd.vision import Detection, LogicalSensors, state_space
from robotd.vision.polar import Measurement, PolarBeliefs
from robotd.vision.statespace import BearingStates

CAMERA = PinholeCamera()
LABELS = ("box", "goal", "charger")


def sensors(**overrides: object) -> LogicalSensors:
    config = dataclasses.replace(FilterConfig(), **overrides)  # type: ignore[arg-type]
    return LogicalSensors(config, labels=LABELS, camera=CAMERA)


def det(label: str, bearing_deg: float, distance_m: float, confidence: float = 1.0
        ) -> Detection:
    return Detection(label, bearing_deg, distance_m, 500, (160.0, 120.0), confidence)


def observe(s: LogicalSensors, detections: list[Detection], pan_deg: float = 0.0,
            times: int = 3) -> None:
    for _ in range(times):
        s.update(detections, pan_deg)


def test_nothing_is_known_at_the_start() -> None:
    states = sensors().states()
    assert set(states) == set(LABELS)
    for state in states.values():
        assert state.bearing_state is None and state.distance_band is None
        assert state.bearing_deg is None and not state.visible


def test_a_detection_makes_the_object_known_where_it_was_seen() -> None:
    s = sensors()
    observe(s, [det("box", 12.0, 0.8), det("goal", -25.0, 1.6)])
    states = s.states()
    box, goal = states["box"], states["goal"]
    assert box.bearing_deg == pytest.approx(12.0, abs=0.5)
    assert box.distance_m == pytest.approx(0.8, rel=0.1)
    edges = FilterConfig().bearing_state_edges_deg
    assert box.bearing_state == BearingStates(edges).index(12.0)
    assert box.distance_band == 2 and box.visible  # "far" beyond 0.6 m
    assert goal.bearing_deg == pytest.approx(-25.0, abs=0.5)
    assert states["charger"].bearing_state is None
    assert s.paper_states() == {"gamma": box.bearing_state, "delta": goal.bearing_state}
    assert s.bearings_deg()["charger"] is None


def test_turning_moves_the_belief_exactly() -> None:
    s = sensors(turn_noise=0.0)
    observe(s, [det("box", 10.0, 1.0)])
    for _ in range(30):
        s.predict(0.0, 0.0, 3.0)  # 90 deg to the left in small steps: the box goes right
    assert s.states()["box"].bearing_deg == pytest.approx(-80.0, abs=0.3)
    for _ in range(45):
        s.predict(0.0, 0.0, -2.0)
    assert s.states()["box"].bearing_deg == pytest.approx(10.0, abs=0.3)


def test_driving_past_an_object_follows_the_geometry() -> None:
    # A sharp range too: the range's uncertainty becomes bearing uncertainty as the robot
    # passes (rightly), and here the motion model itself is under test.
    s = sensors(travel_noise=0.0, drift_deg_per_m=0.0, detection_range_sigma=0.02)
    observe(s, [det("box", math.degrees(math.atan2(0.5, 1.0)), math.hypot(1.0, 0.5))])
    for _ in range(40):
        s.predict(25.0, 0.0, 0.0)  # 1 m forward: the box ends up 0.5 m to the left
    box = s.states()["box"]
    assert box.bearing_deg == pytest.approx(90.0, abs=5.0)  # a 5 deg grid, re-sampled
    assert box.distance_m == pytest.approx(0.5, rel=0.15)


def test_odometry_noise_spreads_an_unseen_belief() -> None:
    s = sensors()
    observe(s, [det("box", 0.0, 1.0)])
    before = s.states()["box"].certainty
    for _ in range(200):
        s.predict(20.0, 0.0, 6.0)  # a long loop without a look at the box
    after = s.states()["box"].certainty
    assert after < before - 0.2


def test_negative_information_moves_mass_out_of_the_view() -> None:
    s = sensors()
    observe(s, [det("box", 5.0, 1.0)], times=1)
    assert s.states()["box"].bearing_state is not None
    for _ in range(10):
        s.update([], 0.0)  # looking at where it was: it is not there
    bearings = s.beliefs.cell_bearings_deg()
    box = s.beliefs.p[0]
    in_view = box[np.abs(bearings) < 25.0].sum()
    assert in_view < 0.05
    assert s.states()["box"].bearing_state is None
    # Looking elsewhere says nothing about the box's old place.
    s2 = sensors()
    observe(s2, [det("box", 5.0, 1.0)], times=1)
    for _ in range(10):
        s2.update([], 120.0)
    assert s2.states()["box"].bearing_deg == pytest.approx(5.0, abs=1.0)


def _view_by_geometry(beliefs: PolarBeliefs, centre_deg: float, hfov_deg: float,
                      nearest_m: float | None, forward_m: float) -> np.ndarray:
    """The camera's view of each cell, from the cells' bearings and ranges, angle by angle."""
    r = np.exp(beliefs.cell_log_ranges())
    bearing = np.radians(beliefs.cell_bearings_deg())
    x, y = r * np.cos(bearing) - forward_m, r * np.sin(bearing)
    off_deg = np.degrees(np.abs(np.angle(np.exp(1j * (np.arctan2(y, x)
                                                          - math.radians(centre_deg))))))
    half, ramp = hfov_deg / 2.0, beliefs.cell_deg / 2.0
    lo, hi = math.cos(math.radians(min(half + ramp, 180.0))), math.cos(math.radians(half - ramp))
    inside = np.clip((np.cos(np.radians(off_deg)) - lo) / (hi - lo), 0.0, 1.0)
    if nearest_m is not None:
        inside *= np.clip(np.log(r / nearest_m) / beliefs._dlog + 0.5, 0.0, 1.0)
    return np.asarray(inside, dtype=np.float64)


@pytest.mark.parametrize("forward_m", [0.0, 0.08])
@pytest.mark.parametrize("nearest_m", [None, 0.3])
def test_the_view_is_where_the_camera_looks_from_any_pending_motion(
        forward_m: float, nearest_m: float | None) -> None:
    beliefs = PolarBeliefs(FilterConfig(), 3)
    rng = np.random.default_rng(7)
    for step in range(40):
        if step % 3:  # now and then the pose is the grid's own (no pending translation)
            beliefs.predict(float(rng.uniform(-30, 60)), float(rng.uniform(-10, 10)),
                            float(rng.uniform(-20, 20)))
        centre, hfov = float(rng.uniform(-170, 170)), float(rng.uniform(30, 90))
        want = _view_by_geometry(beliefs, centre, hfov, nearest_m, forward_m)  # (frames it)
        got = beliefs._visibility(centre, hfov, nearest_m, forward_m)
        np.testing.assert_allclose(got, want, atol=1e-9)
        assert 0.05 < float(got.mean()) < 0.5  # some of the grid is in view, most is not


def test_negative_information_spares_what_is_too_close_to_see() -> None:
    s = sensors()
    observe(s, [det("box", 0.0, 0.12)])  # closer than the floor the camera sees
    for _ in range(10):
        s.update([], 0.0)
    assert s.states()["box"].bearing_deg == pytest.approx(0.0, abs=1.0)


def test_an_outlier_detection_does_not_erase_a_well_known_object() -> None:
    s = sensors()
    observe(s, [det("box", -20.0, 1.0)], times=10)
    s.update([det("box", 100.0, 1.0, confidence=0.2)], 0.0)
    assert s.states()["box"].bearing_deg == pytest.approx(-20.0, abs=1.0)


def test_mass_is_conserved_through_every_step() -> None:
    beliefs = PolarBeliefs(FilterConfig(), 3)
    rng = np.random.default_rng(1)
    for i in range(300):
        beliefs.predict(*rng.normal(0, [30.0, 5.0, 8.0]))
        m = Measurement(float(rng.uniform(-180, 180)), float(rng.uniform(0.2, 3)), 0.9)
        beliefs.update([m if i % 3 else None, None, m], fov_centre_deg=0.0, hfov_deg=60.0,
                       nearest_visible_m=0.3)
        assert np.allclose(beliefs.p.sum(axis=1), 1.0)
        assert beliefs.p.min() >= 0.0


@pytest.mark.parametrize("bad", [
    Measurement(math.nan, 1.0, 0.9), Measurement(10.0, math.inf, 0.9),
    Measurement(10.0, 1.0, math.nan)])
def test_a_garbage_measurement_says_nothing_and_poisons_nothing(bad: Measurement) -> None:
    beliefs = PolarBeliefs(FilterConfig(), 2)
    good = Measurement(-20.0, 1.0, 0.9)
    view = {"fov_centre_deg": 0.0, "hfov_deg": 60.0, "nearest_visible_m": 0.3}
    for _ in range(5):
        beliefs.update([good, good], **view)
    before = beliefs.p.copy()
    beliefs.update([bad, good], **view)
    assert np.isfinite(beliefs.p).all()
    # The garbage row only had the frame's process noise and mixing (no new information).
    assert beliefs.readouts()[0].bearing_deg == pytest.approx(-20.0, abs=1.0)
    assert np.abs(beliefs.p[0] - before[0]).max() < 0.05 * before[0].max()
    for _ in range(3):
        beliefs.update([good, good], **view)
    assert beliefs.readouts()[0].bearing_deg == pytest.approx(-20.0, abs=1.0)


def test_a_non_finite_belief_starts_afresh_instead_of_staying_nan() -> None:
    beliefs = PolarBeliefs(FilterConfig(), 2)
    beliefs.p[0, :] = math.nan  # however it got there
    good = Measurement(30.0, 1.0, 0.9)
    for _ in range(5):
        beliefs.update([good, good], fov_centre_deg=0.0, hfov_deg=60.0, nearest_visible_m=0.3)
    assert np.isfinite(beliefs.p).all() and np.allclose(beliefs.p.sum(axis=1), 1.0)
    assert beliefs.readouts()[0].bearing_deg == pytest.approx(30.0, abs=1.0)


def test_bad_odometry_is_refused() -> None:
    with pytest.raises(ValueError, match="finite"):
        sensors().predict(math.nan, 0.0, 0.0)


def test_reset_forgets() -> None:
    s = sensors()
    observe(s, [det("box", 0.0, 1.0), det("goal", 30.0, 2.0)])
    s.reset("box")
    assert s.states()["box"].bearing_state is None
    assert s.states()["goal"].bearing_state is not None
    s.reset()
    assert all(v.bearing_state is None for v in s.states().values())


def test_unknown_labels_and_duplicates() -> None:
    s = sensors()
    s.update([det("ball", 0.0, 1.0), det("box", 40.0, 1.0, 0.2), det("box", -10.0, 1.0, 0.9)],
             0.0)
    assert s.states()["box"].bearing_deg == pytest.approx(-10.0, abs=1.0)


def test_the_eleven_bearing_states() -> None:
    states = BearingStates((3.0, 9.0, 18.0, 30.0, 60.0))
    assert states.size == 11
    assert states.names() == ("R5", "R4", "R3", "R2", "R1", "C", "L1", "L2", "L3", "L4", "L5")
    cases = {0.0: 5, 3.0: 5, -3.0: 5, 3.01: 6, 9.0: 6, 17.9: 7, -29.0: 2, 45.0: 9,
             -60.0: 1, 61.0: 10, -179.0: 0, 180.0: 0, 200.0: 0, -200.0: 10}
    for bearing, index in cases.items():
        assert states.index(bearing) == index, bearing
    for index in range(11):
        lo, hi = states.bounds_deg(index)
        assert states.index((lo + hi) / 2.0) == index


def test_state_space_describes_the_variables() -> None:
    space = state_space(FilterConfig(), LABELS)
    assert space.sizes() == {"box.bearing": 11, "box.distance": 3, "goal.bearing": 11,
                             "goal.distance": 3, "charger.bearing": 11, "charger.distance": 3}
    plain = space.as_dict()
    assert plain["variables"][1] == {"name": "box.distance", "values": ["touching", "near", "far"]}
    assert plain["edges"]["bearing_deg"] == list(FilterConfig().bearing_state_edges_deg)
    other = state_space(dataclasses.replace(FilterConfig(), distance_band_edges_m=(0.3, 0.7)),
                        LABELS)
    assert other.as_dict() != plain  # a changed bin changes the signature
    assert sensors().state_space() == space


def test_telemetry_is_small_plain_data() -> None:
    s = sensors()
    d = det("box", 8.0, 0.9)
    observe(s, [d])
    fields = s.telemetry([d])
    assert fields["objects"]["box"]["bearing_state"] == "L1"
    assert fields["objects"]["goal"]["bearing_state"] == "unknown"
    assert isinstance(fields["beliefs"]["box"], bytes) and len(fields["beliefs"]["box"]) == 72
    assert max(fields["beliefs"]["box"]) == 255
    assert fields["detections"][0]["label"] == "box"
    marginal = s.bearing_beliefs()["box"]
    assert len(marginal) == 72 and sum(marginal) == pytest.approx(1.0)


@pytest.mark.parametrize(("sector", "turn_deg", "expected"), [
    (40, 1.0, {39: 0.2, 40: 0.8}),  # 20 deg turned to 19 deg: between 15 and 20
    (71, -2.5, {71: 0.5, 0: 0.5}),  # 175 deg turned to 177.5: round past 180 to sector 0
    (0, 2.5, {71: 0.5, 0: 0.5}),  # -180 deg turned to 177.5 the other way
])
def test_a_bearing_marginal_splits_each_cell_between_its_two_sectors(
        sector: int, turn_deg: float, expected: dict[int, float]) -> None:
    beliefs = PolarBeliefs(FilterConfig(), 2)
    beliefs.p[:] = 0.0
    ring = 5
    beliefs.p[0, ring * beliefs.sectors + sector] = 1.0
    beliefs.p[1, :] = 1.0 / beliefs.cells  # the other object: uniform stays uniform
    beliefs.predict(0.0, 0.0, turn_deg)
    marginal = beliefs.bearing_marginals()
    want = np.zeros(beliefs.sectors)
    for j, share in expected.items():
        want[j] = share
    np.testing.assert_allclose(marginal[0], want, atol=1e-9)
    np.testing.assert_allclose(marginal[1], np.full(beliefs.sectors, 1.0 / beliefs.sectors),
                               rtol=1e-9)
