"""The rendered camera: honest geometry, occlusion, colours the vision finds, determinism."""

from __future__ import annotations

import math
import tracemalloc

import cv2
import numpy as np
import pytest

from robotd.config import ColourConfig, VisionConfig
from robotd.hal.camera_model import PinholeCamera
from sim_hal.render import BANK_CHUNK, Renderer, RenderParams, fill_noise_banks
from sim_hal.world import World, WorldParams

from sim_helpers import make_world, run

OBJECTS = VisionConfig().objects


def hsv_mask(image: np.ndarray, colour: ColourConfig) -> np.ndarray:
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    low_sv, high_sv = (colour.sat_min, colour.val_min), (colour.sat_max, colour.val_max)
    if colour.hue_min <= colour.hue_max:
        return cv2.inRange(hsv, (colour.hue_min, *low_sv), (colour.hue_max, *high_sv)) > 0
    return ((cv2.inRange(hsv, (colour.hue_min, *low_sv), (179, *high_sv)) > 0)
            | (cv2.inRange(hsv, (0, *low_sv), (colour.hue_max, *high_sv)) > 0))


def clean_renderer(width: int = 320, height: int = 240) -> Renderer:
    return Renderer(PinholeCamera(width, height, 60.0), RenderParams(noise_sigma=0.0))


@pytest.mark.parametrize(("robot", "box", "pan", "size"), [
    ((1.0, 0.4, 90.0), (1.0, 1.0, 0.0), 0.0, (320, 240)),
    ((1.0, 0.4, 90.0), (1.25, 1.2, 30.0), 0.0, (320, 240)),
    ((0.6, 0.5, 60.0), (1.1, 1.3, -20.0), 10.0, (160, 120)),
    ((1.5, 0.3, 120.0), (0.9, 1.5, 45.0), -15.0, (640, 480)),
])
def test_the_box_appears_at_its_projected_pixels_within_one_pixel(
        robot: tuple[float, float, float], box: tuple[float, float, float], pan: float,
        size: tuple[int, int]) -> None:
    world = make_world(robot_pose=robot, box_pose=box)
    world.set_head_target(pan, -20.0)
    world.step(0.5)
    renderer = clean_renderer(*size)
    scene = world.scene()
    image = renderer.render(scene)
    mask = hsv_mask(image, OBJECTS["box"])
    rows, cols = np.nonzero(mask)
    assert rows.size > 50
    projected = [renderer.project(scene, *corner) for corner in renderer.box_corners(scene)]
    assert all(p is not None for p in projected)
    us = [p[0] for p in projected if p is not None]
    vs = [p[1] for p in projected if p is not None]
    # The silhouette of a convex box spans its corners' projections: pixel centres inside it.
    assert cols.min() == pytest.approx(min(us), abs=1.0)
    assert cols.max() == pytest.approx(max(us), abs=1.0)
    assert rows.min() == pytest.approx(min(vs), abs=1.0)
    assert rows.max() == pytest.approx(max(vs), abs=1.0)
    # And the vision's bearing of the box's centre column matches the true bearing.
    cam = renderer.camera
    true_bearing = math.degrees(math.atan2(box[1] - scene.camera_y_m, box[0] - scene.camera_x_m)
                                - scene.camera_yaw_rad)
    column = cam.column_for_bearing(true_bearing)
    assert min(us) < column < max(us)


def test_the_box_hides_the_goal_panel_and_the_west_wall_hides_the_box() -> None:
    renderer = clean_renderer()
    # In front of the goal: the panel is cut by the box.
    world = make_world(robot_pose=(1.0, 0.6, 90.0), box_pose=(1.0, 1.4, 0.0))
    world.set_head_target(0.0, 0.0)
    world.step(0.5)
    image = renderer.render(world.scene())
    goal = hsv_mask(image, OBJECTS["box"]), hsv_mask(image, OBJECTS["goal"])
    centre_col = image.shape[1] // 2
    column_box, column_goal = goal[0][:, centre_col], goal[1][:, centre_col]
    assert column_box.any()
    top_of_box = np.argmax(column_box)
    assert not column_goal[top_of_box:].any()  # nothing blue drawn over the box
    # From outside the playground, behind the west wall (taller than the box and the lens).
    outside = make_world(robot_pose=(-0.5, 1.0, 0.0), box_pose=(0.25, 1.0, 0.0))
    outside.set_head_target(0.0, 0.0)
    outside.step(0.5)
    assert not hsv_mask(renderer.render(outside.scene()), OBJECTS["box"]).any()
    inside = make_world(robot_pose=(1.0, 1.0, 180.0), box_pose=(0.25, 1.0, 0.0))
    inside.set_head_target(0.0, 0.0)
    inside.step(0.5)
    assert hsv_mask(renderer.render(inside.scene()), OBJECTS["box"]).sum() > 100


@pytest.mark.parametrize("seed", range(6))
def test_objects_are_found_by_the_default_hsv_ranges_under_varied_light(seed: int) -> None:
    world = World(WorldParams(lighting=1.0, start=1), seed=seed)
    renderer = Renderer(PinholeCamera(320, 240, 60.0), RenderParams(noise_sigma=3.0))
    world.reset(seed=seed, options={"robot_pose": (1.3, 0.9, 30.0), "box_pose": (1.65, 1.5, 0.0)})
    # The box, the goal panel and the dock panel are all in view from here, the head turned.
    views = {"box": (0.0, -20.0), "goal": (60.0, 0.0), "charger": (-60.0, -10.0)}
    for label, (pan, tilt) in views.items():
        world.set_head_target(pan, tilt)
        world.step(1.0)
        image = renderer.render(world.scene())
        assert hsv_mask(image, OBJECTS[label]).sum() > 150, label
    # Nothing else (floor, walls, the room, the ceiling) passes for an object: look where
    # there is none, the head swept across the west wall and the room.
    world.reset(seed=seed, options={"robot_pose": (1.0, 1.0, 180.0), "box_pose": (1.8, 0.3, 0)})
    for pan, tilt in ((-40.0, -30.0), (0.0, 0.0), (40.0, 15.0), (90.0, -20.0)):
        world.set_head_target(pan, tilt)
        world.step(1.0)
        image = renderer.render(world.scene())
        for colour in OBJECTS.values():
            assert hsv_mask(image, colour).sum() <= 0.001 * image.shape[0] * image.shape[1]


def test_the_same_seed_gives_the_same_frames_and_seeds_differ() -> None:
    def frames(seed: int) -> list[bytes]:
        world = World(WorldParams(start=2), seed=seed)
        renderer = Renderer(PinholeCamera(160, 120, 60.0))
        out = []
        for _ in range(4):
            run(world, 0.2, 200, 150, check_every_step=False)
            out.append(renderer.render(world.scene()).tobytes())
        return out

    a, b, c = frames(5), frames(5), frames(6)
    assert a == b
    assert a != c
    assert len(set(a)) == 4  # the noise changes from frame to frame


def test_the_same_instant_renders_the_same_whatever_was_rendered_before() -> None:
    world = World(seed=1)
    r1, r2 = Renderer(), Renderer()
    scene = world.scene()
    first = r1.render(scene).copy()
    world.step(0.3)
    r2.render(world.scene())  # r2 has rendered another frame first
    assert np.array_equal(r2.render(scene), first)


def test_noise_has_the_asked_level_and_lighting_changes_brightness() -> None:
    world = make_world()
    quiet = clean_renderer().render(world.scene()).astype(float)
    noisy = Renderer(PinholeCamera(), RenderParams(noise_sigma=4.0)).render(world.scene())
    diff = noisy.astype(float) - quiet
    assert diff.std() == pytest.approx(4.0, rel=0.1)
    levels = []
    for seed in range(5):
        lit = World(WorldParams(lighting=1.0), seed=seed)
        levels.append(clean_renderer().render(lit.scene()).mean())
    assert max(levels) - min(levels) > 5.0


def _banks_in_one_go(seed: int, sigma: float, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The banks as the renderer drew them before the chunked fill: all float64 at once."""
    noise = np.rint(np.random.default_rng(seed).normal(0.0, sigma, size))
    np.clip(noise, -255, 255, out=noise)
    return (np.maximum(noise, 0.0).astype(np.uint8), np.maximum(-noise, 0.0).astype(np.uint8))


@pytest.mark.parametrize(("seed", "sigma"), [(0, 3.0), (12345, 4.0), (7, 150.0)])
@pytest.mark.parametrize("size", [1, BANK_CHUNK - 1, 2 * BANK_CHUNK, 345601])
def test_the_chunked_noise_bank_is_bit_identical_to_one_draw(seed: int, sigma: float,
                                                             size: int) -> None:
    # The simulator is deterministic per seed and tests depend on its frames: filling the
    # bank chunk by chunk must not change a single value (sigma 150 exercises the clipping).
    pos, neg = np.empty(size, np.uint8), np.empty(size, np.uint8)
    fill_noise_banks(pos, neg, np.random.default_rng(seed), sigma)
    want_pos, want_neg = _banks_in_one_go(seed, sigma, size)
    assert np.array_equal(pos, want_pos) and np.array_equal(neg, want_neg)


def test_the_renderer_fills_its_bank_as_one_draw_would() -> None:
    renderer = Renderer(PinholeCamera(320, 240, 60.0), RenderParams(noise_sigma=4.0))
    renderer.render(make_world().scene())
    seed, size = renderer._bank_seed, renderer._bank_pos.size
    assert seed is not None and size == 345601
    want_pos, want_neg = _banks_in_one_go(seed, 4.0, size)
    assert np.array_equal(renderer._bank_pos, want_pos)
    assert np.array_equal(renderer._bank_neg, want_neg)


def test_refilling_the_bank_needs_no_frame_sized_temporaries() -> None:
    renderer = Renderer(PinholeCamera(320, 240, 60.0), RenderParams(noise_sigma=4.0))
    renderer._fill_bank(1, 4.0)  # allocates the banks themselves
    tracemalloc.start()
    try:
        renderer._fill_bank(2, 4.0)  # a new episode's seed: the banks are redrawn in place
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1024 * 1024, peak  # one draw in float64 was ~11 MB at this size


def test_render_alternates_two_buffers_and_checks_out() -> None:
    renderer = clean_renderer(64, 48)
    scene = make_world().scene()
    a = renderer.render(scene)
    b = renderer.render(scene)
    assert a.shape == (48, 64, 3) and a.dtype == np.uint8
    assert a is not b and np.array_equal(a, b)
    out = np.zeros((48, 64, 3), np.uint8)
    assert renderer.render(scene, out) is out
    with pytest.raises(ValueError, match="out must be"):
        renderer.render(scene, np.zeros((10, 10, 3), np.uint8))


def test_looking_straight_down_at_the_floor_and_up_at_the_ceiling() -> None:
    world = make_world()
    renderer = clean_renderer(80, 60)
    world.set_head_target(0.0, -45.0)
    world.step(1.0)
    down = renderer.render(world.scene())
    world.set_head_target(0.0, 20.0)
    world.step(1.0)
    up = renderer.render(world.scene())
    hsv_down = cv2.cvtColor(down, cv2.COLOR_BGR2HSV)
    assert np.median(hsv_down[..., 1]) < 40  # the grey mat fills the view
    assert np.array_equal(up[0, 0], np.array([188, 192, 196], np.uint8))  # the ceiling
    assert not np.array_equal(down[0, 0], up[0, 0])
