"""Names a package re-exports but imports only when first used (PEP 562).

``import robotd.vision`` must not cost OpenCV, nor ``import robotd.persist`` the tables'
transfer tools: a package maps each lazy name to the submodule defining it, and its module
``__getattr__`` (called only for names not found) imports that submodule then.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_getattr(package: str, sources: Mapping[str, str], namespace: dict[str, Any]
                 ) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``package``: ``name`` from ``sources[name]``, then cached.

    ``namespace`` is the package's ``globals()``: a name once imported is found there
    directly, so ``__getattr__`` runs once per name.
    """

    def module_getattr(name: str) -> Any:
        source = sources.get(name)
        if source is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(source), name)
        namespace[name] = value
        return value

    return module_getattr
