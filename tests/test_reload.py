"""SIGHUP's reload: the live keys take effect, the others keep their running values, named."""

from __future__ import annotations

import dataclasses

import pytest

from robotd.config import config_from_dict
from robotd.errors import ConfigError
from robotd.reload import plan_reload


def test_live_keys_take_effect_and_the_rest_keep_their_running_values() -> None:
    running = config_from_dict({})
    box = dataclasses.asdict(running.vision.objects["box"])
    new = config_from_dict({
        "tick": {"rate_hz": 5},
        "telemetry": {"rates_hz": {"health": 4.0, "perception": 0.0}, "endpoint":
                      "tcp://127.0.0.1:6000"},
        "vision": {"objects": {"box": {**box, "sat_min": 200}}},
        "filter": {"bearing_state_edges_deg": [10.0, 30.0]},
        "asm": {"dbm_threshold": 0.6},
    })
    result, kept = plan_reload(running, new)
    assert result.tick.rate_hz == 5
    assert result.telemetry.rates_hz["health"] == 4.0
    assert result.vision.objects["box"].sat_min == 200
    assert result.telemetry.endpoint == running.telemetry.endpoint
    assert result.filter == running.filter and result.asm == running.asm
    assert sorted(kept) == ["[asm] dbm_threshold", "[filter] bearing_state_edges_deg",
                            "[telemetry] endpoint"]


def test_a_new_set_of_object_labels_needs_a_restart() -> None:
    running = config_from_dict({})
    objects = {k: dataclasses.asdict(v) for k, v in running.vision.objects.items()}
    objects["ball"] = objects["box"]
    result, kept = plan_reload(running, config_from_dict({"vision": {"objects": objects}}))
    assert kept == ["[vision] objects"] and result.vision == running.vision


def test_nothing_changed_is_nothing_kept() -> None:
    running = config_from_dict({"tick": {"rate_hz": 7}})
    result, kept = plan_reload(running, config_from_dict({"tick": {"rate_hz": 7}}))
    assert result == running and kept == []


def test_a_mixture_that_is_not_a_valid_config_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    running = config_from_dict({})
    new = config_from_dict({"tick": {"rate_hz": 5}})

    def invalid(*_: object, **__: object) -> object:
        raise ValueError("no")

    monkeypatch.setattr(dataclasses, "replace", invalid)
    with pytest.raises(ConfigError, match=r"\[tick\]"):
        plan_reload(running, new)
