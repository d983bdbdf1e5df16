"""The config loader: defaults, partial overrides, and one clear line for every bad value."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from robotd.config import Config, config_from_dict, load_config, with_overrides
from robotd.errors import ConfigError


def test_defaults_match_the_architecture_page() -> None:
    config = Config()
    assert config.tick.rate_hz == 10
    assert (config.camera.width_px, config.camera.height_px) == (320, 240)
    assert config.camera.fps == 15
    assert config.camera.hfov_deg == 60
    assert config.telemetry.endpoint == "tcp://127.0.0.1:5555"
    assert config.control.endpoint == "tcp://127.0.0.1:5556"
    assert config.persist.state_dir == "/var/lib/robotd"
    assert set(config.vision.objects) == {"box", "goal", "charger"}


def test_a_partial_table_changes_only_its_keys() -> None:
    config = config_from_dict({"vision": {"objects": {"box": {"hue_min": 160}}}})
    box = config.vision.objects["box"]
    assert box.hue_min == 160
    assert box.hue_max == Config().vision.objects["box"].hue_max
    assert set(config.vision.objects) == {"box", "goal", "charger"}


def test_a_new_object_can_be_added() -> None:
    config = config_from_dict({"vision": {"objects": {"ball": {"hue_min": 20, "hue_max": 30}}}})
    assert config.vision.objects["ball"].hue_max == 30
    assert "box" in config.vision.objects


@pytest.mark.parametrize(("data", "message"), [
    ({"tick": {"rate_hz": 0}}, "[tick] rate_hz = 0.0: must be in [1, 100]"),
    ({"tick": {"rate_hz": 0.05}}, "[tick] rate_hz = 0.05: must be in [1, 100]"),
    ({"tick": {"rate_hz": "fast"}}, "[tick] rate_hz = 'fast': expected a number"),
    ({"tick": {"rat_hz": 5}}, "[tick]: unknown key 'rat_hz' (did you mean rate_hz?)"),
    ({"camera": {"width_px": 320.5}}, "[camera] width_px = 320.5: expected an integer"),
    ({"camera": {"width_px": True}}, "[camera] width_px = True: expected an integer"),
    ({"vision": {"objects": {"box": {"hue_min": 200}}}},
     "[vision.objects.box] hue_min = 200: must be in [0, 179]"),
    ({"vision": {"objects": {"bxo": {"hue_min": 165}}}},
     "[vision.objects.bxo]: a new entry must give hue_max (did you mean box?)"),
    ({"learn": {"learner": "sarsa"}}, "[learn] learner = 'sarsa': expected one of"),
    ({"asm": {"pattern_actions": {"turn": ["spin"]}}},
     "[asm] pattern_actions.turn: no primitive action spin in [actions.primitives]"),
    ({"learn": {"alpha": 0}}, "[learn] alpha = 0.0: must be in (0, 1]"),
    # what the learner library would refuse later, refused here with the file's name
    ({"learn": {"spql_variant": "shortest"}},
     "[learn] spql_variant = 'shortest': expected one of 'path', 'bound', 'paper'"),
    ({"learn": {"eta": 5.0}}, "[learn] eta = 5.0: must be in (0, 1] for spql_variant 'path'"),
    ({"learn": {"eta": 0.0, "spql_variant": "bound"}},
     "[learn] eta = 0.0: must be in (0, 1] for spql_variant 'bound'"),
    ({"learn": {"eta": 101, "spql_variant": "paper"}}, "must be in [0, 100] for spql_variant"),
    ({"asm": {"pattern_actions": {"move-to-position": ["moveF"]}}},
     "'move-to-position' is not a learned action pattern (learned: move-to-the-position, "
     "turn, push); did you mean move-to-the-position?"),
    ({"actions": {"primitives": {"spin": {"left_mm_s": 1.0}}}},
     "[actions.primitives.spin]: missing key 'right_mm_s'"),
    ({"persist": {"debounce_s": 10, "max_interval_s": 5}},
     "[persist] max_interval_s = 5.0: must be at least debounce_s"),
    ({"robot": "r1"}, "[top level] robot = 'r1': expected a table"),
    # what the serial protocol's 16-bit fields cannot carry
    ({"pantilt": {"pan_max_deg": 400}}, "[pantilt] pan_max_deg = 400.0: must be in [-180, 180]"),
    ({"robot": {"max_speed_mm_s": 40000}},
     "[robot] max_speed_mm_s = 40000.0: must be at most 10000"),
    # a primitive the drive would clamp: the robot would not do what its tables say
    ({"actions": {"primitives": {"moveF": {"left_mm_s": 900, "right_mm_s": 200}}}},
     "[actions.primitives.moveF] left_mm_s = 900: above [robot] max_speed_mm_s (300)"),
    ({"nonsense": {}}, "[top level]: unknown key 'nonsense'"),
])
def test_bad_values_name_the_key_and_the_value(data: dict, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        config_from_dict(data, source="robotd.toml")
    assert str(info.value).startswith("robotd.toml: ")
    assert message in str(info.value)


def test_load_reports_malformed_toml_with_the_file_name(tmp_path: Path) -> None:
    path = tmp_path / "robotd.toml"
    path.write_text("[tick\nrate_hz = 5\n")
    with pytest.raises(ConfigError, match=r"robotd\.toml: malformed TOML"):
        load_config(path)


def test_load_reports_binary_and_missing_files(tmp_path: Path) -> None:
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match="not a UTF-8 text file"):
        load_config(binary)
    with pytest.raises(ConfigError, match="cannot read the config"):
        load_config(tmp_path / "missing.toml")


def test_load_reads_a_valid_file(tmp_path: Path) -> None:
    path = tmp_path / "robotd.toml"
    path.write_text('[robot]\nid = "r7"\n[tick]\nrate_hz = 20\n')
    config = load_config(path)
    assert config.robot.robot_id == "r7"
    assert config.tick.period_s == pytest.approx(0.05)


def test_overrides_are_validated() -> None:
    config = with_overrides(Config(), run={"seed": 4})
    assert config.run.seed == 4
    with pytest.raises(ConfigError, match=r"\[run\] seed = -1"):
        with_overrides(Config(), run={"seed": -1})
    with pytest.raises(ConfigError, match=r"\[run\] seed = 18446744073709551615.*4294967295"):
        with_overrides(Config(), run={"seed": 2**64 - 1})


def test_the_deploy_example_config_is_valid() -> None:
    example = Path(__file__).resolve().parent.parent / "deploy" / "robotd.toml"
    config = load_config(example)
    assert config.hal.url.startswith("serial://")


def test_cli_exits_2_with_one_line_on_a_bad_config(tmp_path: Path, robotd_cmd: list[str],
                                                   subprocess_env: dict[str, str]) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[tick]\nrate_hz = -3\n")
    result = subprocess.run([*robotd_cmd, "run", "--config", str(path), "--fast", "--ticks",
                             "1", "--state-dir", str(tmp_path / "s")],
                            capture_output=True, text=True, env=subprocess_env, timeout=60)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert lines == [f"robotd: error: {path}: [tick] rate_hz = -3.0: must be in [1, 100]"]


def test_a_config_saved_with_a_byte_order_mark_loads(tmp_path: Path) -> None:
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf[robot]\nid = \"r7\"\n")
    assert load_config(path).robot.robot_id == "r7"


def test_the_cameras_tilt_must_be_one_the_head_can_take(tmp_path: Path) -> None:
    path = tmp_path / "tilt.toml"
    path.write_text("[camera]\ntilt_deg = 90\n")
    with pytest.raises(ConfigError, match=r"\[camera\] tilt_deg = 90.*-45 .. 20"):
        load_config(path)
    path.write_text("[camera]\ntilt_deg = -60\n[pantilt]\ntilt_min_deg = -70\n")
    assert load_config(path).camera.tilt_deg == -60


def test_mirrored_patterns_need_repertoires_closed_under_the_mirror_image() -> None:
    on = {"asm": {"mirror_patterns": ["turn", "push"]}}
    assert config_from_dict(on).asm.mirror_patterns == ("turn", "push")
    lopsided = {"asm": {"mirror_patterns": ["turn"],
                        "pattern_actions": {"turn": ["turnL", "turnR", "turnLL"]}}}
    with pytest.raises(ConfigError, match=r"pattern_actions.turn has turnLL .* not its mirror "
                                          r"image turnRR"):
        config_from_dict(lopsided)
    # the same repertoire is fine for a pattern that is not mirrored
    assert config_from_dict({"asm": lopsided["asm"] | {"mirror_patterns": ["push"]}}
                            ).asm.mirror_patterns == ("push",)
    # a primitive without any twin in the set
    veer = {"asm": {"mirror_patterns": ["push"],
                    "pattern_actions": {"push": ["moveF", "veerL"]}},
            "actions": {"primitives": {"veerL": {"left_mm_s": 100.0, "right_mm_s": 180.0}}}}
    with pytest.raises(ConfigError, match=r"has veerL .* no primitive .* wheel speeds swapped"):
        config_from_dict(veer)
    for bad in (["search"], ["turn", "turn"], ["tunr"]):
        with pytest.raises(ConfigError, match=r"mirror_patterns.*a learned action pattern"):
            config_from_dict({"asm": {"mirror_patterns": bad}})
