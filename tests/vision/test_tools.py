"""``robotd vision detect|inspect|calibrate``: output on simulator frames, errors on bad files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from robotd.cli import main

from .simscenes import SceneMaker

SAMPLE = SceneMaker(21).render(0, (1.0, 0.4, 90.0), (1.05, 1.1, 10.0), pan_deg=10.0)


@pytest.fixture(scope="module")
def scene_png(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A simulator frame: the robot at the paper's start 1, the box ahead, head panned 10."""
    assert SAMPLE is not None
    path = tmp_path_factory.mktemp("frames") / "start1.png"
    cv2.imwrite(str(path), SAMPLE.image)
    return path


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_detect_json_is_one_document_of_detections(scene_png: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(["vision", "detect", str(scene_png), "--json", "--pan", "10"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    labels = [d["label"] for d in doc["detections"]]
    assert labels == ["box", "goal"]
    box = doc["detections"][0]
    assert set(box) >= {"label", "bearing_deg", "distance_m", "area_px", "centroid_px",
                        "confidence"}
    # The box is just right of straight ahead (the head looks 10 deg left of it).
    assert SAMPLE is not None
    assert box["bearing_deg"] == pytest.approx(SAMPLE.truth["box"].bearing_deg, abs=2.0)
    assert box["distance_m"] == pytest.approx(SAMPLE.truth["box"].distance_m, rel=0.1)
    assert doc["pan_deg"] == 10.0


def test_detect_text(scene_png: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(["vision", "detect", str(scene_png)], capsys)
    assert code == 0
    assert out.splitlines()[0].startswith("box")


def test_inspect_draws_on_a_copy(scene_png: Path, tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    out_png = tmp_path / "out.png"
    code, out, err = run(["vision", "inspect", str(scene_png), "-o", str(out_png)], capsys)
    assert code == 0, err
    assert "box" in out
    drawn = cv2.imread(str(out_png))
    original = cv2.imread(str(scene_png))
    assert drawn.shape == original.shape
    changed = np.any(drawn != original, axis=2)
    assert changed.mean() > 0.05  # masks tinted, boxes and labels drawn
    umask = os.umask(0)
    os.umask(umask)
    assert out_png.stat().st_mode & 0o777 == 0o666 & ~umask  # as open() would make it


def test_inspect_never_overwrites_its_input(scene_png: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    copy = tmp_path / "frame.png"
    copy.write_bytes(scene_png.read_bytes())
    code, _, err = run(["vision", "inspect", str(copy), "-o", str(copy)], capsys)
    assert code == 2 and "overwrite the input" in err
    assert copy.read_bytes() == scene_png.read_bytes()
    code, _, err = run(["vision", "inspect", str(copy), "-o", str(tmp_path / "x.xyz")], capsys)
    assert code == 2 and "cannot write" in err


def test_calibrate_suggests_a_range_that_finds_the_box(
        scene_png: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A rectangle inside the box (which spans x 182..298, y 39..143 of this frame).
    code, out, err = run(["vision", "calibrate", str(scene_png), "--object", "box",
                          "--roi", "200,60,70,60", "--json"], capsys)
    assert code == 0, err
    suggestion = json.loads(out)
    assert suggestion["coverage"] > 0.97
    assert suggestion["outside_largest_blob_px"] < 20
    config = tmp_path / "robotd.toml"
    code, toml, _ = run(["vision", "calibrate", str(scene_png), "--object", "box",
                         "--roi", "200,60,70,60"], capsys)
    assert code == 0 and "[vision.objects.box]" in toml
    config.write_text(toml)
    code, out, err = run(["vision", "detect", str(scene_png), "--json", "--config",
                          str(config)], capsys)
    assert code == 0, err
    assert next(d["label"] for d in json.loads(out)["detections"]) == "box"


def test_calibrate_warns_when_the_background_around_the_object_matches(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A red box on an orange-brown floor: a loose ROI takes the floor's hue too, and the
    # floor touches the ROI, so it is no "other blob" the first warning would name.
    image = np.zeros((240, 320, 3), np.uint8)
    image[:] = cv2.cvtColor(np.uint8([[[12, 170, 150]]]), cv2.COLOR_HSV2BGR)[0, 0]
    image[90:140, 140:190] = cv2.cvtColor(np.uint8([[[177, 220, 200]]]), cv2.COLOR_HSV2BGR)[0, 0]
    path = tmp_path / "floor.png"
    cv2.imwrite(str(path), image)
    code, loose, _ = run(["vision", "calibrate", str(path), "--object", "box", "--roi",
                          "120,60,90,100"], capsys)
    assert code == 0 and "WARNING: the range's blob reaching into the ROI spreads" in loose
    code, tight, _ = run(["vision", "calibrate", str(path), "--object", "box", "--roi",
                          "150,100,30,30", "--json"], capsys)
    assert code == 0 and json.loads(tight)["spill_pixels"] < 2 * 30 * 30
    # a label that is no bare TOML key comes out quoted, so the table loads
    code, toml, _ = run(["vision", "calibrate", str(path), "--object", "Kiste_rötlich", "--roi",
                         "150,100,30,30"], capsys)
    assert code == 0 and '[vision.objects."Kiste_rötlich"]' in toml


@pytest.mark.parametrize(("roi", "message"), [
    ("1,2,3", "four integers"), ("a,b,c,d", "four integers"), ("0,0,0,5", "positive"),
    ("300,200,50,50", "outside the 320x240 image"), ("0,200,40,40", "coloured pixels"),
])
def test_calibrate_bad_roi(scene_png: Path, roi: str, message: str,
                           capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(["vision", "calibrate", str(scene_png), "--object", "box", "--roi", roi],
                       capsys)
    assert code == 2
    assert message in err and err.startswith("robotd: error:") and err.count("\n") == 1


def _bad_files(tmp: Path) -> dict[str, tuple[Path, str]]:
    empty = tmp / "empty.png"
    empty.write_bytes(b"")
    text = tmp / "notes.png"
    text.write_text("this is not an image\n")
    grey = tmp / "grey.png"
    cv2.imwrite(str(grey), np.full((240, 320), 128, np.uint8))
    grey_rgb = tmp / "grey_rgb.png"
    cv2.imwrite(str(grey_rgb), np.full((240, 320, 3), 90, np.uint8))
    big = tmp / "big.png"
    cv2.imwrite(str(big), np.full((480, 640, 3), (10, 200, 30), np.uint8))
    deep = tmp / "deep.png"
    cv2.imwrite(str(deep), np.full((240, 320, 3), (1000, 200, 30), np.uint16))
    truncated = tmp / "cut.png"
    _ok, png = cv2.imencode(".png", np.full((240, 320, 3), (10, 200, 30), np.uint8))
    truncated.write_bytes(png.tobytes()[:200])
    fifo = tmp / "fifo.png"
    if not fifo.exists():
        os.mkfifo(fifo)
    return {
        "fifo": (fifo, "not a regular file"),  # would block for ever
        "device": (Path("/dev/zero"), "not a regular file"),  # would never end
        "empty": (empty, "the file is empty"),
        "text": (text, "not an image file"),
        "grey": (grey, "greyscale"),
        "grey_rgb": (grey_rgb, "every pixel is grey"),
        "wrong size": (big, "640x480 but the camera is configured as 320x240"),
        "16-bit": (deep, "uint16"),
        "truncated": (truncated, "not an image file"),
        "missing": (tmp / "nope.png", "cannot read"),
        "directory": (tmp, "is a directory"),
    }


@pytest.mark.parametrize("case", ["empty", "text", "grey", "grey_rgb", "wrong size", "16-bit",
                                  "truncated", "missing", "directory", "fifo", "device"])
@pytest.mark.parametrize("command", ["detect", "inspect"])
def test_bad_images_are_one_line_errors(case: str, command: str, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    path, message = _bad_files(tmp_path)[case]
    argv = ["vision", command, str(path)]
    if command == "inspect":
        argv += ["-o", str(tmp_path / "out.png")]
    code, out, err = run(argv, capsys)
    assert code == 2
    assert err.startswith("robotd: error:") and err.count("\n") == 1, err
    assert message in err
    assert "Traceback" not in err and out == ""
    assert not (tmp_path / "out.png").exists()


def test_a_subprocess_gets_exit_2_and_no_traceback(tmp_path: Path,
                                                   subprocess_env: dict[str, str]) -> None:
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    result = subprocess.run([sys.executable, "-m", "robotd", "vision", "detect", str(bad),
                             "--json"], capture_output=True, text=True, env=subprocess_env,
                            timeout=60, check=False)
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr


def test_a_bad_config_is_an_error_too(scene_png: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "bad.toml"
    config.write_text("[vision.objects.box]\nhue_min = 500\n")
    code, _, err = run(["vision", "detect", str(scene_png), "--config", str(config)], capsys)
    assert code == 2 and "hue_min = 500" in err
