"""The issue's quality figures, measured on simulator frames (docs/vision.md has more).

Every sample is its own episode of the simulated world: lighting drawn as the simulator
draws it (``lighting=1``: brightness, colour cast and light direction per episode, drifting
within it; a random moment of the drift), sensor noise on, the robot anywhere in the
playground looking roughly at the object with the head panned up to 20 deg either way.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from sim_hal.render import Renderer
from sim_hal.world import World, WorldParams

from .simscenes import CHARGER_PANEL_CENTRE, GOAL_PANEL_CENTRE, SceneMaker, extractor, score


@pytest.fixture(scope="module")
def box_score():  # type: ignore[no-untyped-def]
    return score(SceneMaker(11).facing((0, 0), 220), ("box",))["box"]


def test_box_recall_and_bearing(box_score) -> None:  # type: ignore[no-untyped-def]
    s = box_score
    assert s.visible >= 180
    assert s.recall >= 0.99, s.summary()
    errors = np.abs(s.errors_deg)
    assert len(errors) >= 100
    assert np.percentile(errors, 99) <= 2.0, s.summary()
    # Closer than 0.5 m (the box then fills a third of the frame) its silhouette's centroid
    # is up to ~3 deg off its centre's bearing (docs/vision.md); beyond, within 2 deg.
    assert errors.max() <= 3.0, s.summary()
    assert s.errors_beyond(0.5).max() <= 2.0, s.summary()


def test_box_distance_to_its_near_face(box_score) -> None:  # type: ignore[no-untyped-def]
    d = np.array(box_score.distances)
    relative = d[:, 1] / d[:, 0] - 1.0
    assert abs(np.median(relative)) <= 0.06, box_score.distance_summary()
    assert np.percentile(np.abs(relative), 95) <= 0.12, box_score.distance_summary()


def test_goal_recall_and_bearing() -> None:
    s = score(SceneMaker(12).facing(GOAL_PANEL_CENTRE, 160, box=(0.3, 0.3)), ("goal",))["goal"]
    assert s.visible >= 120
    assert s.recall >= 0.99, s.summary()
    # The goal is a 0.5 m patch and a panel: its largest part's bearing is the panel's
    # beyond ~1 m; nearer, the patch takes over (docs/vision.md).
    far = s.errors_beyond(1.0)
    assert len(far) >= 20
    assert far.max() <= 2.0, s.summary()


def test_charger_recall_and_bearing() -> None:
    s = score(SceneMaker(13).facing(CHARGER_PANEL_CENTRE, 160, box=(0.3, 1.7)),
              ("charger",))["charger"]
    assert s.visible >= 120
    assert s.recall >= 0.99, s.summary()
    errors = np.abs(s.errors_deg)
    assert np.percentile(errors, 99) <= 2.0, s.summary()
    assert errors.max() <= 2.5, s.summary()


def test_no_false_detections_when_the_objects_are_out_of_view() -> None:
    scores = score(SceneMaker(14).anywhere(260), ("box", "goal", "charger"))
    for s in scores.values():
        assert s.absent >= 30, s.summary()
        assert s.false == 0, s.summary()


def test_stronger_lighting_variation_still_finds_the_box() -> None:
    # lighting=2 doubles the simulator's default variation (+-36 % brightness, +-14 % cast).
    s = score(SceneMaker(15, lighting=2.0).facing((0, 0), 120), ("box",))["box"]
    assert s.recall >= 0.99, s.summary()
    assert np.percentile(np.abs(s.errors_deg), 99) <= 2.5, s.summary()


def _render_box_ahead(near_face_m: float, *, noise_sigma: float = 0.0) -> npt.NDArray[np.uint8]:
    """The box straight ahead, its near face ``near_face_m`` from the pan axis (lights even)."""
    world = World(WorldParams(lighting=0.0), seed=1)
    world.reset(seed=1, options={"robot_pose": (1.0, 0.3, 90.0),
                                 "box_pose": (1.0, 0.3 + near_face_m + 0.1, 0.0)})
    world.step(0.5)
    image = Renderer().render(world.scene()).astype(np.float64)
    if noise_sigma:
        image += np.random.default_rng(3).normal(0.0, noise_sigma, image.shape)
    return np.clip(image, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("near_face_m", [0.13, 0.16, 0.2, 0.25, 0.3])
def test_a_box_touching_the_robot_is_as_near_as_it_is(near_face_m: float) -> None:
    # Its base is below the picture: the top edge's plane gives the distance, and from a
    # camera above the box that edge is the top face's far one (0.2 m further).
    [box] = [d for d in extractor().detect(_render_box_ahead(near_face_m)) if d.label == "box"]
    assert box.distance_m == pytest.approx(near_face_m, abs=0.03)


def test_sensor_noise_does_not_switch_the_distance_model() -> None:
    # Stray pixels of another object's colour under the box's base are no occlusion (a box
    # standing in front of the goal's panel is: tests of the goal's distance).
    objects = extractor()
    image = _render_box_ahead(0.5)
    [clean] = [d for d in objects.detect(image) if d.label == "box"]
    x, y, w, h = clean.bbox_px
    for dx in (0.3, 0.6):  # two goal-blue pixels of sensor noise just under its base
        image[y + h, x + int(dx * w)] = (200, 60, 20)
    [noisy] = [d for d in objects.detect(image) if d.label == "box"]
    assert noisy.distance_m == pytest.approx(clean.distance_m, rel=0.02)
