"""Simulator frames with ground truth, for the vision quality tests and the figures in docs.

Every sample is a fresh episode of the simulated world (its own lighting, drawn as the
simulator draws it, at a random time of its slow drift) with the robot and the box placed
explicitly, rendered by the simulator's own renderer, plus what the camera *should* see: the
true body-frame bearing and distance of each object and the area of its projected outline
inside the image.  ``python -m tests.vision.simscenes`` prints the figures on many samples.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from robotd.config import Config, VisionConfig
from robotd.hal.camera_model import PinholeCamera
from robotd.vision.extract import ObjectExtractor
from sim_hal import layout
from sim_hal.errors import SimInputError
from sim_hal.render import Renderer, RenderParams
from sim_hal.world import SceneState, World, WorldParams

CAMERA = PinholeCamera()

# The point each object's bearing is measured to, and its corners for the projected outline.
GOAL_PANEL_CENTRE = (1.0, 2.0)
CHARGER_PANEL_CENTRE = (2.0, 0.55)


def goal_corners() -> list[tuple[float, float, float]]:
    """The goal's floor patch and wall panel (the two parts of the blue object)."""
    panel = layout.GOAL_PANEL
    return ([(x, y, 0.0) for x, y in layout.GOAL.corners()]
            + [(x, panel.face_offset_m, z) for x in (panel.span_min_m, panel.span_max_m)
               for z in (panel.z_min_m, panel.z_max_m)])


def charger_corners() -> list[tuple[float, float, float]]:
    """The charger's green panel on the east wall."""
    panel = layout.DOCK_PANEL
    return [(panel.face_offset_m, y, z) for y in (panel.span_min_m, panel.span_max_m)
            for z in (panel.z_min_m, panel.z_max_m)]


@dataclass(frozen=True)
class Truth:
    """What the camera should see of one object."""

    bearing_deg: float  # body frame, to the object's reference point
    distance_m: float  # body frame, to its near side
    area_px: int | None  # projected outline inside the image, less what the box hides (0: not
    # in view; None: partly behind the camera, unknown)
    full: bool  # the whole outline is inside the image


@dataclass(frozen=True)
class Sample:
    """One rendered frame and its truth."""

    index: int
    image: np.ndarray
    pan_deg: float
    tilt_deg: float
    truth: dict[str, Truth]


def body_bearing_deg(x_m: float, y_m: float, robot: tuple[float, float, float]) -> float:
    """Bearing of a world point from the robot (x, y, heading_rad), positive left."""
    angle = math.degrees(math.atan2(y_m - robot[1], x_m - robot[0]) - robot[2])
    return (angle + 180.0) % 360.0 - 180.0


def outline(renderer: Renderer, scene: SceneState, corners: list[tuple[float, float, float]],
            ) -> tuple[np.ndarray | None, bool]:
    """(mask of the projected convex outline inside the image, wholly inside).

    The mask is ``None`` when part of the object is behind the camera (no trustworthy
    outline: such samples count neither as visible nor as absent).
    """
    projected = [renderer.project(scene, *c) for c in corners]
    if any(p is None for p in projected):
        return None, False
    points = np.array(projected, dtype=np.float64)
    w, h = renderer.camera.width_px, renderer.camera.height_px
    if np.any(np.abs(points) > 1e5):
        return None, False
    full = bool(np.all((points[:, 0] >= 0) & (points[:, 0] <= w - 1)
                       & (points[:, 1] >= 0) & (points[:, 1] <= h - 1)))
    canvas = np.zeros((h, w), np.uint8)
    hull = cv2.convexHull(np.rint(points).astype(np.int32))
    cv2.fillConvexPoly(canvas, hull, 255)
    return canvas, full


def _area(mask: np.ndarray | None, hidden_by: np.ndarray | None = None) -> int | None:
    if mask is None:
        return None
    if hidden_by is not None:
        mask = cv2.bitwise_and(mask, cv2.bitwise_not(hidden_by))
    return int(cv2.countNonZero(mask))


class SceneMaker:
    """Renders samples of the PBIG world; all randomness from one seeded generator."""

    def __init__(self, seed: int, *, lighting: float = 1.0, noise_sigma: float = 3.0) -> None:
        self.rng = np.random.default_rng(seed)
        self.world = World(WorldParams(lighting=lighting), seed=seed)
        self.renderer = Renderer(CAMERA, RenderParams(noise_sigma=noise_sigma))
        self._episode_seed = seed * 100_003

    def render(self, index: int, robot: tuple[float, float, float],
               box: tuple[float, float, float], pan_deg: float = 0.0,
               tilt_deg: float = -20.0) -> Sample | None:
        """One sample (robot and box poses in metres and degrees), ``None`` if impossible."""
        world = self.world
        self._episode_seed += 1
        try:
            world.reset(seed=self._episode_seed, options={"robot_pose": robot, "box_pose": box})
        except SimInputError:
            return None
        world.set_head_target(pan_deg, tilt_deg)
        world.step(0.25)  # the servos get there (200 deg/s); the wheels stand still
        pan, tilt = world.head_angles_deg()
        # A random moment of the episode's slowly drifting light.
        scene = dataclasses.replace(world.scene(), time_s=float(self.rng.uniform(0.0, 120.0)))
        image = self.renderer.render(scene).copy()
        pose = world.robot_pose()
        rob = (pose.x_m, pose.y_m, pose.heading_rad)
        bx, by = world.box_pose().x_m, world.box_pose().y_m
        box_mask, box_full = outline(self.renderer, scene, self.renderer.box_corners(scene))
        goal_mask, goal_full = outline(self.renderer, scene, goal_corners())
        dock_mask, dock_full = outline(self.renderer, scene, charger_corners())
        half = world.params.physics.box_size_m / 2.0
        box_distance = math.hypot(bx - rob[0], by - rob[1]) - half
        goal_distance = _distance_to_rect(rob, layout.GOAL)
        dock_distance = math.hypot(CHARGER_PANEL_CENTRE[0] - rob[0],
                                   CHARGER_PANEL_CENTRE[1] - rob[1])
        # The box is the only thing that can stand between the camera and the goal or dock.
        goal_area = _area(goal_mask, box_mask if box_distance < goal_distance else None)
        dock_area = _area(dock_mask, box_mask if box_distance < dock_distance else None)
        box_area = _area(box_mask)
        goal_hidden = goal_area != _area(goal_mask)
        dock_hidden = dock_area != _area(dock_mask)
        truth = {
            "box": Truth(body_bearing_deg(bx, by, rob), box_distance, box_area, box_full),
            "goal": Truth(body_bearing_deg(*GOAL_PANEL_CENTRE, rob), goal_distance, goal_area,
                          goal_full and not goal_hidden),
            "charger": Truth(body_bearing_deg(*CHARGER_PANEL_CENTRE, rob), dock_distance,
                             dock_area, dock_full and not dock_hidden),
        }
        return Sample(index, image, pan, tilt, truth)

    def facing(self, target: tuple[float, float], count: int, *, spread_deg: float = 35.0,
               min_distance_m: float = 0.3, pan_spread_deg: float = 20.0,
               box: tuple[float, float] | None = None) -> Iterator[Sample]:
        """Samples with the robot anywhere in the playground looking roughly at ``target``.

        With ``box`` ``None`` the box is the target (placed at random); otherwise it is put
        at ``box`` (out of the way).
        """
        made = 0
        index = 0
        while made < count:
            index += 1
            tx, ty = target
            if box is None:
                tx, ty = (float(v) for v in self.rng.uniform(0.3, 1.7, 2))
                box_pose = (tx, ty, float(self.rng.uniform(-180, 180)))
            else:
                box_pose = (box[0], box[1], 0.0)
            rx, ry = (float(v) for v in self.rng.uniform(0.15, 1.85, 2))
            if math.hypot(tx - rx, ty - ry) < min_distance_m:
                continue
            heading = math.degrees(math.atan2(ty - ry, tx - rx)) + float(
                self.rng.uniform(-spread_deg, spread_deg))
            pan = float(self.rng.uniform(-pan_spread_deg, pan_spread_deg))
            sample = self.render(index, (rx, ry, heading), box_pose, pan)
            if sample is not None:
                made += 1
                yield sample

    def anywhere(self, count: int) -> Iterator[Sample]:
        """Samples with the robot and the box anywhere, the robot facing any way."""
        made = 0
        index = 0
        while made < count:
            index += 1
            rx, ry = (float(v) for v in self.rng.uniform(0.15, 1.85, 2))
            bx, by = (float(v) for v in self.rng.uniform(0.3, 1.7, 2))
            sample = self.render(index, (rx, ry, float(self.rng.uniform(-180, 180))),
                                 (bx, by, float(self.rng.uniform(-180, 180))),
                                 float(self.rng.uniform(-60, 60)))
            if sample is not None:
                made += 1
                yield sample


def _distance_to_rect(robot: tuple[float, float, float], rect: layout.Rect) -> float:
    dx = max(rect.x_min - robot[0], 0.0, robot[0] - rect.x_max)
    dy = max(rect.y_min - robot[1], 0.0, robot[1] - rect.y_max)
    return math.hypot(dx, dy)


def extractor(vision: VisionConfig | None = None) -> ObjectExtractor:
    """The extractor with the default config (the simulator's camera geometry)."""
    cfg = Config()
    return ObjectExtractor(vision or cfg.vision, CAMERA,
                           camera_height_mm=cfg.camera.height_mm, tilt_deg=cfg.camera.tilt_deg)


@dataclass
class Score:
    """Detection quality of one object over a set of samples."""

    label: str
    visible: int = 0  # samples with >= 50 px of the object in view
    found: int = 0
    absent: int = 0  # samples with none of it in view
    false: int = 0
    errors_deg: list[float] = dataclasses.field(default_factory=list)  # wholly in view
    distances: list[tuple[float, float]] = dataclasses.field(default_factory=list)

    @property
    def recall(self) -> float:
        """Found / visible."""
        return self.found / self.visible if self.visible else 1.0

    def summary(self) -> str:
        """One line of figures."""
        e = np.abs(np.array(self.errors_deg)) if self.errors_deg else np.zeros(1)
        return (f"{self.label}: recall {self.found}/{self.visible} = {self.recall:.4f}, "
                f"false {self.false}/{self.absent}, bearing error (wholly in view, "
                f"n={len(self.errors_deg)}) median {np.median(e):.2f} p99 "
                f"{np.percentile(e, 99):.2f} max {e.max():.2f} deg; " + self.distance_summary())

    def distance_summary(self) -> str:
        """Relative distance error (detected / true - 1) percentiles."""
        if not self.distances:
            return "no distances"
        d = np.array(self.distances)
        rel = d[:, 1] / np.maximum(d[:, 0], 1e-3) - 1.0
        return (f"distance error median {np.median(rel):+.3f}, 5..95 % "
                f"{np.percentile(rel, 5):+.3f}..{np.percentile(rel, 95):+.3f}")

    def errors_beyond(self, near_m: float) -> np.ndarray:
        """Absolute bearing errors of the objects at least ``near_m`` away."""
        d = np.array(self.distances)
        e = np.abs(np.array(self.errors_deg))
        return e[d[:, 0] >= near_m] if len(e) else e


def score(samples: Iterator[Sample], labels: tuple[str, ...], *,
          ex: ObjectExtractor | None = None, min_area_px: int = 50,
          max_error_distance_m: float | None = None) -> dict[str, Score]:
    """Run the extractor over samples and score each label.

    Recall counts every sample with at least ``min_area_px`` of the object in view (cut by
    the border or not), false detections every sample with none of it in view; the bearing
    error only objects wholly in view (a cut blob's centroid is not the object's), and only
    those at least ``max_error_distance_m`` away when given.
    """
    ex = ex or extractor()
    scores = {label: Score(label) for label in labels}
    for sample in samples:
        found = {d.label: d for d in ex.detect(sample.image, sample.pan_deg,
                                               tilt_deg=sample.tilt_deg)}
        for label in labels:
            truth = sample.truth[label]
            s = scores[label]
            det = found.get(label)
            if truth.area_px is None:
                continue
            if truth.area_px >= min_area_px:
                s.visible += 1
                s.found += det is not None
            elif truth.area_px == 0:
                s.absent += 1
                s.false += det is not None
            far_enough = (max_error_distance_m is None
                          or truth.distance_m >= max_error_distance_m)
            if det is not None and truth.full and truth.area_px >= min_area_px and far_enough:
                s.errors_deg.append((det.bearing_deg - truth.bearing_deg + 180) % 360 - 180)
                s.distances.append((truth.distance_m, det.distance_m))
    return scores


def main() -> None:
    """Print the figures of docs/vision.md (many samples; a minute or two)."""
    import sys

    lighting = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
    maker = SceneMaker(1, lighting=lighting)
    box = score(maker.facing((0, 0), 2000), ("box",))["box"]
    print(box.summary())
    for near in (0.3, 0.4, 0.5, 0.6):
        e = box.errors_beyond(near)
        print(f"  box at >= {near} m: n={len(e)} max {e.max():.2f} p99 {np.percentile(e, 99):.2f}")
    goal = score(maker.facing(GOAL_PANEL_CENTRE, 1000, box=(0.3, 0.3)), ("goal",))["goal"]
    print(goal.summary())
    for near in (0.5, 0.8, 1.0, 1.2):
        e = goal.errors_beyond(near)
        print(f"  goal at >= {near} m: n={len(e)} max {e.max():.2f} p99 {np.percentile(e, 99):.2f}")
    print(score(maker.facing(CHARGER_PANEL_CENTRE, 1000, box=(0.3, 1.7)), ("charger",))
          ["charger"].summary())
    for s in score(maker.anywhere(2000), ("box", "goal", "charger")).values():
        print("anywhere", s.summary())


if __name__ == "__main__":
    main()
