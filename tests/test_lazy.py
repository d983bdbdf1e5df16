"""Lazy re-exports: a name is imported from its submodule when first used, then cached."""

from __future__ import annotations

import sys
from typing import Any

import pytest

from robotd.lazy import lazy_getattr


def test_a_lazy_name_is_imported_on_first_use_and_cached() -> None:
    sys.modules.pop("colorsys", None)
    namespace: dict[str, Any] = {}
    getattr_ = lazy_getattr("pkg", {"rgb_to_hsv": "colorsys"}, namespace)
    assert "colorsys" not in sys.modules
    function = getattr_("rgb_to_hsv")
    assert "colorsys" in sys.modules and function(1.0, 0.0, 0.0) == (0.0, 1.0, 1.0)
    assert namespace["rgb_to_hsv"] is function  # the package finds it directly from now on


def test_an_unknown_name_is_an_attribute_error_naming_the_package() -> None:
    getattr_ = lazy_getattr("pkg", {}, {})
    with pytest.raises(AttributeError, match="module 'pkg' has no attribute 'nope'"):
        getattr_("nope")


def test_the_packages_use_it() -> None:
    import robotd.persist
    import robotd.vision

    with pytest.raises(AttributeError, match=r"robotd\.vision"):
        _ = robotd.vision.NoSuchThing  # type: ignore[attr-defined]
    assert callable(robotd.persist.diff_tables)
