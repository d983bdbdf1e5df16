"""``file://`` replays a recording, paced by the daemon's clock (real or simulated)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from robotd.clock import SimClock
from robotd.errors import HalError
from robotd.hal.registry import HalSettings, create_camera


def _write_video(path: Path, frames: int, *, fps: float = 10.0, size=(64, 48)) -> Path:
    # MJPG in .avi is written and read by both OpenCV 4.6 (bookworm) and the 5.x wheels.
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, size)
    assert writer.isOpened()
    for index in range(frames):
        image = np.zeros((size[1], size[0], 3), np.uint8)
        image[:, :, 2] = (index % 25) * 10  # the red level numbers the frame
        writer.write(image)
    writer.release()
    return path


def _number(frame) -> int:
    return round(float(frame.image[:, :, 2].mean()) / 10)


@pytest.fixture
def clock() -> SimClock:
    return SimClock(100.0)


@pytest.fixture
def sim_settings(clock) -> HalSettings:
    return HalSettings(clock=clock, camera_width_px=64, camera_height_px=48)


def test_frames_are_paced_by_the_clock_at_the_files_rate(tmp_path, clock, sim_settings) -> None:
    video = _write_video(tmp_path / "run.avi", 20)
    with create_camera(f"file://{video}", sim_settings) as camera:
        assert camera.fps == 10.0
        first = camera.latest()
        assert first is not None and (first.seq, _number(first)) == (0, 0)
        assert first.stamp_s == 100.0
        clock.advance(0.05)
        assert camera.latest() is first  # not due yet: the same frame, not a new one
        clock.advance(0.06)
        second = camera.latest()
        assert second is not None and (second.seq, _number(second)) == (1, 1)
        clock.advance(0.35)  # 0.46 s in: frame 4; frames 2 and 3 were skipped
        fourth = camera.latest()
        assert fourth is not None and (fourth.seq, _number(fourth)) == (4, 4)
        assert fourth.stamp_s == pytest.approx(100.4)
        assert fourth.image.shape == (48, 64, 3) and fourth.image.dtype == np.uint8
        assert camera.fault is None


def test_without_loop_the_recording_ends(tmp_path, clock, sim_settings) -> None:
    video = _write_video(tmp_path / "run.avi", 5)
    with create_camera(f"file://{video}", sim_settings) as camera:
        clock.advance(0.45)
        last = camera.latest()
        assert last is not None and last.seq == 4
        clock.advance(0.1)
        assert camera.latest() is None
        assert camera.fault == "end of recording"


def test_loop_replays_from_the_start_with_seq_still_increasing(tmp_path, clock,
                                                               sim_settings) -> None:
    video = _write_video(tmp_path / "run.avi", 5)
    with create_camera(f"file://{video}?loop=1", sim_settings) as camera:
        seen = []
        for _ in range(12):
            frame = camera.latest()
            assert frame is not None
            seen.append((frame.seq, _number(frame)))
            clock.advance(0.1)
        assert [s for s, _ in seen] == list(range(12))
        assert [n for _, n in seen] == [0, 1, 2, 3, 4, 0, 1, 2, 3, 4, 0, 1]
        assert camera.fault is None


def test_fps_override_and_resize(tmp_path, clock) -> None:
    video = _write_video(tmp_path / "run.avi", 10)
    settings = HalSettings(clock=clock, camera_width_px=32, camera_height_px=24)
    with create_camera(f"file://{video}?fps=5", settings) as camera:
        assert camera.fps == 5.0
        clock.advance(0.25)
        frame = camera.latest()
        assert frame is not None and frame.seq == 1 and frame.image.shape == (24, 32, 3)


def test_a_long_stall_skips_ahead_instead_of_grabbing_a_backlog(tmp_path, clock,
                                                                sim_settings) -> None:
    video = _write_video(tmp_path / "run.avi", 100)
    with create_camera(f"file://{video}?loop=1", sim_settings) as camera:
        clock.advance(1000.0)
        frame = camera.latest()
        assert frame is not None and frame.seq == 1  # the timeline moved, the file did not
        clock.advance(0.1)
        next_frame = camera.latest()
        assert next_frame is not None and next_frame.seq == 2


def test_bad_files_are_one_line_errors(tmp_path, sim_settings) -> None:
    with pytest.raises(HalError, match="no such file"):
        create_camera(f"file://{tmp_path}/none.avi", sim_settings).open()
    with pytest.raises(HalError, match="a folder, not a video file"):
        create_camera(f"file://{tmp_path}", sim_settings).open()
    junk = tmp_path / "junk.avi"
    junk.write_bytes(b"not a video at all" * 100)
    with pytest.raises(HalError, match=r"junk\.avi"):
        create_camera(f"file://{junk}", sim_settings).open()
    with pytest.raises(HalError, match="unknown parameter"):
        create_camera(f"file://{junk}?lop=1", sim_settings)
    with pytest.raises(HalError, match="three slashes"):
        create_camera("file://relative/run.avi", sim_settings)
    with pytest.raises(HalError, match="not a boolean"):
        create_camera(f"file://{junk}?loop=maybe", sim_settings)


def test_close_is_idempotent_and_reopen_restarts(tmp_path, clock, sim_settings) -> None:
    video = _write_video(tmp_path / "run.avi", 5)
    camera = create_camera(f"file://{video}", sim_settings)
    camera.open()
    clock.advance(0.3)
    assert camera.latest().seq == 3
    camera.close()
    camera.close()
    camera.open()
    assert camera.latest().seq == 0
    camera.close()


def test_a_looped_still_image_is_decoded_once_at_the_cameras_rate(
        tmp_path, clock, sim_settings, monkeypatch: pytest.MonkeyPatch) -> None:
    still = tmp_path / "scene.png"
    image = np.zeros((480, 640, 3), np.uint8)
    image[:, :, 2] = 70
    assert cv2.imwrite(str(still), image)
    decoded: list[str] = []
    real_imread = cv2.imread
    monkeypatch.setattr(cv2, "imread", lambda *a: decoded.append(a[0]) or real_imread(*a))
    monkeypatch.setattr(cv2, "VideoCapture", None)  # an image is not opened as a video
    with create_camera(f"file://{still}?loop=1", sim_settings) as camera:
        assert camera.fps == 15.0  # the configured rate, not OpenCV's 25 for an image
        frames = []
        for _ in range(40):
            clock.advance(0.1)
            frames.append(camera.latest())
        assert all(f is not None and _number(f) == 7 for f in frames)
        assert frames[-1].image.shape == (48, 64, 3)  # fitted to the camera
        seqs = [f.seq for f in frames]
        assert seqs == sorted(set(seqs)) and seqs[-1] == 60  # new frames, 15 a second
        assert camera.fault is None
    assert decoded == [str(still)]  # a large photo decoded once, not once per frame
    with create_camera(f"file://{still}", sim_settings) as camera:  # without loop: one frame
        assert camera.latest() is not None
        clock.advance(0.2)
        assert camera.latest() is None and camera.fault.startswith("end of recording (a still")
