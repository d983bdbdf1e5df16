"""The signature of the state and action spaces tables were learned in, and how two differ.

A signature is a plain map such as ``{"states": {"gamma": 12, "delta": 12, "box_band": 4},
"actions": ["moveF", ...], "patterns": [...]}``.  Q values indexed by state 7 and action 3 only
mean something with the same discretisation and the same action list, so tables whose
signature differs from the robot's are refused, with every difference spelled out.

The digest is SHA-256 over the canonical JSON text of the signature (keys sorted, no spaces,
UTF-8), so another tool can recompute it (see docs/tables.md).
"""

from __future__ import annotations

import importlib
import json
import math
from collections.abc import Callable, Mapping
from typing import Any

from robotd.errors import TableError
from robotd.persist.errors import SignatureMismatchError
from robotd.persist.plain import describe, key_path

DIGEST_BYTES = 32


def _sha256_constructor() -> Callable[[bytes], Any]:
    # CPython's own SHA-256 (built into Debian's python3.11) first: hashlib would load OpenSSL's
    # libcrypto (~3 MB resident, ~3 ms) at every start for this one 32-byte digest.
    for name in ("_sha256", "_sha2"):  # the module's name in 3.11, and from 3.12
        try:
            constructor: Callable[[bytes], Any] = importlib.import_module(name).sha256
        except (ImportError, AttributeError):
            continue
        return constructor
    import hashlib  # a build without them has OpenSSL's

    return hashlib.sha256


_sha256 = _sha256_constructor()


def canonical_json(signature: Mapping[str, Any]) -> bytes:
    """The canonical text the digest is computed over."""
    try:
        text = json.dumps(signature, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                          allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise TableError(f"the signature must be JSON-like plain data: {exc}") from None
    return text.encode("utf-8")


def signature_digest(signature: Mapping[str, Any]) -> bytes:
    """SHA-256 of :func:`canonical_json` (32 bytes)."""
    return bytes(_sha256(canonical_json(signature)).digest())


def signature_differences(ours: Any, theirs: Any, path: str = "", *, here: str = "here",
                          there: str = "in the file") -> list[str]:
    """Every difference between two signatures, as phrases like ``gamma: 12 here, 11 in the file``.

    Maps are compared key by key, lists element by element (with the items only one side
    has named), everything else by value.  ``here`` and ``there`` name the two sides.  An
    empty list means the signatures agree.
    """
    where = path or "signature"
    if isinstance(ours, Mapping) and isinstance(theirs, Mapping):
        found: list[str] = []
        for key in sorted(set(ours) | set(theirs), key=str):
            sub = key_path(path, key)
            if key not in theirs:
                found.append(f"{sub}: {describe(ours[key])} {here}, absent {there}")
            elif key not in ours:
                found.append(f"{sub}: absent {here}, {describe(theirs[key])} {there}")
            else:
                found.extend(signature_differences(ours[key], theirs[key], sub, here=here,
                                                   there=there))
        return found
    if isinstance(ours, list) and isinstance(theirs, list):
        if ours == theirs:
            return []
        if all(isinstance(v, str | int) for v in ours + theirs):
            only_ours = [v for v in ours if v not in theirs]
            only_theirs = [v for v in theirs if v not in ours]
            if only_ours or only_theirs:
                parts = []
                if only_ours:
                    parts.append(f"{describe(only_ours)} only {here}")
                if only_theirs:
                    parts.append(f"{describe(only_theirs)} only {there}")
                return [f"{where}: {', '.join(parts)}"]
            return [f"{where}: the same items in another order ({describe(ours)} {here}, "
                    f"{describe(theirs)} {there})"]
        if len(ours) != len(theirs):
            return [f"{where}: {len(ours)} items {here}, {len(theirs)} {there}"]
        found = []
        for i, (a, b) in enumerate(zip(ours, theirs, strict=True)):
            found.extend(signature_differences(a, b, f"{where}[{i}]", here=here, there=there))
        return found
    if _same_value(ours, theirs):
        return []
    return [f"{where}: {describe(ours)} {here}, {describe(theirs)} {there}"]


def _same_value(a: Any, b: Any) -> bool:
    # 12 and 12.0 are the same bin count; True and 1 are not the same thing in a signature.
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return a == b or (isinstance(a, float) and isinstance(b, float)
                          and math.isnan(a) and math.isnan(b))
    return type(a) is type(b) and bool(a == b)


def check_signature(expected: Mapping[str, Any], found: Mapping[str, Any], source: str) -> None:
    """Raise :class:`SignatureMismatchError` naming every difference, if there is any."""
    differences = signature_differences(expected, found)
    if differences:
        shown = "; ".join(differences[:6])
        more = f"; and {len(differences) - 6} more" if len(differences) > 6 else ""
        raise SignatureMismatchError(
            f"{source}: learned in other state/action spaces than this robot's: {shown}{more}")
