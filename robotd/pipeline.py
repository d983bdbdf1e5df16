"""One pass of perception and decision: HAL -> vision -> logical sensors -> brain -> HAL.

The daemon and the experiments share this: the daemon adds sockets, saving and systemd
around it; ``robotd experiment`` drives it on simulated time with the arena's episodes.
Nothing here touches the disk or a socket, and nothing allocates per tick what it can
allocate once (the extractor's buffers are made on the first frame).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from robotd.config import Config
from robotd.hal.base import PowerStatus
from robotd.hal.bundle import Hal, Outcome
from robotd.hal.camera_model import PinholeCamera
from robotd.odometry import OdometryIntegrator
from robotd.records import record
from robotd.tickstats import TickStats

if TYPE_CHECKING:
    from robotd.asm.types import Brain, MotorCommand, Observation
    from robotd.vision import Detection, ObjectExtractor


@record(frozen=True, slots=True)
class Sensed:
    """What one tick perceived and decided."""

    observation: Observation
    detections: list[Detection] | None  # None: no new frame this tick
    command: MotorCommand | None  # None: paused
    outcome: Outcome | None  # the arena's verdict (simulator only)
    power: PowerStatus


def head_at_exposure(last: tuple[float, float, float] | None, stamp_s: float, now_s: float,
                     pan_deg: float, tilt_deg: float) -> tuple[float, float]:
    """The head's (pan, tilt) at ``stamp_s``, between ``last`` (time, pan, tilt) and now's.

    The angles read now are up to a frame period (67 ms at 15 fps) newer than the frame: a
    search sweeping at 120 deg/s would see every object 4-8 deg off, always to the side the
    sweep goes (and a sweep always starts the same way).  Linear between the two readings; a
    frame older than ``last`` takes ``last``'s angles, one not older than now takes now's.
    """
    if last is None or stamp_s >= now_s or now_s <= last[0]:
        return pan_deg, tilt_deg
    then_s, then_pan, then_tilt = last
    share = min(max((stamp_s - then_s) / (now_s - then_s), 0.0), 1.0)
    return then_pan + share * (pan_deg - then_pan), then_tilt + share * (tilt_deg - then_tilt)


class Pipeline:
    """Perception and decision over an open HAL, for a brain."""

    def __init__(self, config: Config, hal: Hal, brain: Brain,
                 stats: TickStats | None = None) -> None:
        from robotd.vision import LogicalSensors

        self.config = config
        self.hal = hal
        self.brain = brain
        self.stats = stats or TickStats()
        cam = hal.camera
        self.camera_model = PinholeCamera(cam.width_px, cam.height_px, cam.hfov_deg)
        self.extractor = self._extractor(config)
        self.sensors = LogicalSensors(config.filter, labels=tuple(config.vision.objects),
                                      camera=self.camera_model,
                                      camera_height_mm=config.camera.height_mm,
                                      tilt_deg=config.camera.tilt_deg,
                                      head_forward_mm=config.vision.head_forward_mm)
        self.odometry = OdometryIntegrator(config.robot.wheel_base_mm)
        self._last_frame_seq = -1
        # The head as the last tick read it, (time, pan, tilt): a frame was exposed between
        # two readings, and the head may have turned since (see head_at).
        self._last_head: tuple[float, float, float] | None = None

    def _extractor(self, config: Config) -> ObjectExtractor:
        from robotd.vision import ObjectExtractor

        return ObjectExtractor(config.vision, self.camera_model,
                               camera_height_mm=config.camera.height_mm,
                               tilt_deg=config.camera.tilt_deg)

    def reconfigure(self, config: Config) -> None:
        """A reloaded config: new colour ranges and mask clean-up from the next frame on.

        The caller keeps what needs a restart as it was (:mod:`robotd.reload`).
        """
        if config.vision != self.config.vision:
            self.extractor = self._extractor(config)
        self.config = config

    def head_at(self, stamp_s: float, now_s: float, pan_deg: float,
                tilt_deg: float) -> tuple[float, float]:
        """The head's (pan, tilt) at the exposure of a frame (:func:`head_at_exposure`)."""
        return head_at_exposure(self._last_head, stamp_s, now_s, pan_deg, tilt_deg)

    def sense_and_decide(self, now_s: float, *, paused: bool = False) -> Sensed:
        """Read the devices, perceive, and let the brain choose (unless paused)."""
        from robotd.asm.types import Observation

        hal, stats = self.hal, self.stats
        frame = hal.camera.latest()
        odo = hal.drive.odometry()
        pan_deg, tilt_deg = hal.pantilt.angles()
        power = hal.power.status()
        bumpers = hal.drive.bumpers()
        stats.lap("camera")

        detections: list[Detection] | None = None
        frame_pan_deg, frame_tilt_deg = pan_deg, tilt_deg
        if frame is not None and frame.seq != self._last_frame_seq:
            self._last_frame_seq = frame.seq
            frame_pan_deg, frame_tilt_deg = self.head_at(frame.stamp_s, now_s, pan_deg,
                                                         tilt_deg)
            detections = self.extractor.detect(frame.image, frame_pan_deg,
                                               tilt_deg=frame_tilt_deg)
        self._last_head = (now_s, pan_deg, tilt_deg)
        stats.lap("vision")

        motion = self.odometry.step(odo)
        if not motion.is_still:
            self.sensors.predict(motion.forward_mm, motion.left_mm, motion.turn_deg)
        if detections is not None:
            self.sensors.update(detections, frame_pan_deg, tilt_deg=frame_tilt_deg)
        stats.lap("filters")

        outcome = hal.arena.outcome() if hal.arena is not None else None
        extra: dict[str, Any] = {"bumpers": bumpers}
        if hal.arena is not None:
            extra["box_in_goal"] = outcome is Outcome.SUCCESS
        obs = Observation(
            now_s=now_s,
            states=self.sensors.states(),
            bearings_deg=self.sensors.bearings_deg(),
            visible=frozenset(d.label for d in detections) if detections else frozenset(),
            battery=hal.power.charge_fraction(power),
            charging=power.charging,
            pan_deg=pan_deg,
            tilt_deg=tilt_deg,
            extra=extra,
        )
        command = None if paused else self.brain.step(obs)
        stats.lap("asm")
        return Sensed(obs, detections, command, outcome, power)

    def act(self, command: MotorCommand | None) -> None:
        """Send the command to the wheels and the head (nothing when paused)."""
        if command is not None:
            self.hal.drive.set_wheel_speeds(command.left_mm_s, command.right_mm_s)
            self.hal.pantilt.set_angles(command.pan_deg, command.tilt_deg)
        self.stats.lap("hal_write")

    def reset_episode(self) -> None:
        """A new episode: the objects may be anywhere, the pose starts again."""
        self.sensors.reset()
        self.odometry.reset()
        self._last_head = None  # the head may have been put back too: no reading to span
        self.brain.reset()
