"""``import robotd.vision`` stays light: the ASM and the table store import it for the states."""

from __future__ import annotations

import subprocess
import sys


def test_importing_the_package_loads_neither_opencv_nor_numpy() -> None:
    code = ("import sys, robotd.vision as v\n"
            "space = v.state_space(__import__('robotd.config').config.FilterConfig(), ('box',))\n"
            "assert space.sizes()['box.bearing'] == 11\n"
            "print(sorted(m for m in ('cv2', 'numpy') if m in sys.modules))\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=60, check=True)
    assert result.stdout.strip() == "[]"


def test_the_lazy_names_resolve() -> None:
    from robotd import vision

    assert vision.ObjectExtractor.__name__ == "ObjectExtractor"
    assert vision.LogicalSensors.__name__ == "LogicalSensors"
    assert set(vision.__all__) >= {"Detection", "ObjectExtractor", "LogicalSensors",
                                   "ObjectState", "StateSpace", "state_space"}
