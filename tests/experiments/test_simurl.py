"""The experiments keep the config's simulator parameters and set only their protocol's."""

from __future__ import annotations

import logging
from urllib.parse import parse_qsl, urlsplit

import pytest

from robotd.config import Config, with_overrides
from robotd.errors import ConfigError
from robotd.experiments.plan import Scenario
from robotd.experiments.simurl import experiment_url


def _params(url: str) -> dict[str, str]:
    parts = urlsplit(url)
    assert (parts.scheme, parts.netloc) == ("sim", "pbig")
    return dict(parse_qsl(parts.query))


def test_the_default_config_gives_the_protocol_alone() -> None:
    assert experiment_url(Config(), seed=3, battery=1.0, drain=0.01) == (
        "sim://pbig?seed=3&battery=1.0&drain=0.01")


def test_the_configs_simulator_parameters_are_kept_and_the_protocol_wins(caplog) -> None:
    config = with_overrides(Config(), hal={"url": "sim://pbig?noise=0&slip=0&seed=99"})
    with caplog.at_level(logging.WARNING):
        url = Scenario().url(config, 4)
    assert _params(url) == {"seed": "4", "battery": "0.4", "drain": "10.0", "noise": "0",
                            "slip": "0"}
    assert "the experiment sets seed itself" in caplog.text


def test_a_robot_config_is_used_with_the_simulator_and_said_so(caplog) -> None:
    config = with_overrides(Config(), hal={"url": "serial:///dev/ttyUSB0?baud=115200"})
    with caplog.at_level(logging.WARNING):
        url = experiment_url(config, seed=1)
    assert url == "sim://pbig?seed=1"
    assert "is not the simulator" in caplog.text


def test_a_malformed_url_is_a_config_error() -> None:
    config = with_overrides(Config(), hal={"url": "sim://pbig?a=1&a=2"})
    with pytest.raises(ConfigError, match="given twice"):
        experiment_url(config, seed=1)


def test_the_pbig_experiment_runs_in_the_configs_world(tmp_path) -> None:
    # Byte-identical before; now the config's lighting reaches the simulator.
    from robotd.experiments.pbig import run_seed

    quiet = with_overrides(Config(), hal={"url": "sim://pbig?noise=0&slip=0"})
    a = run_seed(Config(), learner="hand", trials=1, starts=1, seed=1)
    b = run_seed(quiet, learner="hand", trials=1, starts=1, seed=1)
    assert a != b
