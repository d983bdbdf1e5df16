"""The signature digest: SHA-256 of the canonical JSON, without OpenSSL in the daemon."""

from __future__ import annotations

import hashlib
import subprocess
import sys

import pytest

from robotd.persist.signature import canonical_json, signature_digest


@pytest.mark.parametrize("signature", [
    {}, {"states": {"gamma": 12, "delta": 12}, "actions": ["moveF", "turnL"]},
    {"pattern_states": {"push": "(box.bearing, phi, goal.distance)"}, "edges": [4.0, 10.5]},
    {"unicode": "Größe ✓", "nested": [[1, 2], {"b": None, "a": True}]},
])
def test_the_digest_is_sha256_of_the_canonical_json(signature: dict[str, object]) -> None:
    digest = signature_digest(signature)
    assert digest == hashlib.sha256(canonical_json(signature)).digest()
    assert isinstance(digest, bytes) and len(digest) == 32


def test_computing_it_does_not_load_openssl() -> None:
    # hashlib maps OpenSSL's libcrypto (3.6 MB of RSS) for what CPython's own module does.
    code = ("import sys\nfrom robotd.persist.signature import signature_digest\n"
            "signature_digest({'a': 1})\nprint('_hashlib' in sys.modules)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=60, check=True)
    assert result.stdout.strip() == "False"
