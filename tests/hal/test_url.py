"""HAL URLs and the backend registry."""

from __future__ import annotations

import pytest

from robotd.clock import SimClock
from robotd.errors import HalError
from robotd.hal.registry import HalSettings, create_camera, create_hal
from robotd.hal.url import HalUrl


def test_parse_splits_scheme_netloc_path_and_params() -> None:
    url = HalUrl.parse("serial:///dev/ttyUSB0?baud=115200")
    assert (url.scheme, url.netloc, url.path) == ("serial", "", "/dev/ttyUSB0")
    assert url.get_int("baud", 9600) == 115200
    sim = HalUrl.parse("sim://pbig?seed=3&noise=0.5&trace=yes")
    assert sim.netloc == "pbig"
    assert sim.get_float("noise", 1.0) == 0.5
    assert sim.get_bool("trace", False) is True
    assert sim.get_int("start", 0) == 0


@pytest.mark.parametrize(("text", "call", "message"), [
    ("sim://pbig?seed=x", lambda u: u.get_int("seed", 0), "seed='x' is not an integer"),
    ("sim://pbig?seed=-1", lambda u: u.get_int("seed", 0, minimum=0), "outside"),
    ("sim://pbig?noise=nan", lambda u: u.get_float("noise", 0.0, minimum=0.0), "outside"),
    ("sim://pbig?flag=maybe", lambda u: u.get_bool("flag", False), "not a boolean"),
    ("sim://pbig?mode=z", lambda u: u.get_str("mode", "a", choices={"a", "b"}), "not one of"),
    ("sim://pbig?sede=1", lambda u: u.check_params({"seed"}), "unknown parameter(s) sede"),
])
def test_bad_parameters_are_named(text: str, call, message: str) -> None:
    with pytest.raises(HalError) as info:
        call(HalUrl.parse(text))
    assert message in str(info.value)
    assert text in str(info.value)


def test_repeated_parameters_and_missing_schemes_are_refused() -> None:
    with pytest.raises(HalError, match="given twice"):
        HalUrl.parse("sim://pbig?seed=1&seed=2")
    with pytest.raises(HalError, match="no scheme"):
        HalUrl.parse("/dev/ttyUSB0")
    for text in ("sim://pbig#seed=3", "sim://pbig?seed=3#"):  # a typo for ?, or a stray #
        with pytest.raises(HalError, match="a fragment"):
            HalUrl.parse(text)


def test_unknown_schemes_list_the_known_ones() -> None:
    settings = HalSettings(clock=SimClock())
    with pytest.raises(HalError, match=r"no robot backend .*sim://"):
        create_hal("bogus://x", settings)
    with pytest.raises(HalError, match=r"no camera backend .*v4l2://"):
        create_camera("bogus://x", settings)
