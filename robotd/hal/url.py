"""HAL URLs: ``scheme://netloc/path?key=value``, as pyserial's ``serial_for_url``."""

from __future__ import annotations

import math
from dataclasses import field
from urllib.parse import parse_qsl, urlsplit

from robotd.errors import HalError
from robotd.records import record


@record(frozen=True)
class HalUrl:
    """A parsed HAL URL with typed, validated access to its query parameters."""

    text: str
    scheme: str
    netloc: str
    path: str
    params: dict[str, str] = field(default_factory=dict)

    @classmethod
    def parse(cls, text: str) -> HalUrl:
        """Parse ``text``; an URL without a scheme or with a repeated parameter is an error."""
        parts = urlsplit(text)
        if not parts.scheme:
            raise HalError(f"HAL URL {text!r} has no scheme (expected e.g. sim://pbig)")
        if parts.fragment or text.endswith("#"):
            raise HalError(f"HAL URL {text!r}: a fragment (#...) means nothing here; "
                           "parameters go after ?")
        pairs = parse_qsl(parts.query, keep_blank_values=True)
        params: dict[str, str] = {}
        for key, value in pairs:
            if key in params:
                raise HalError(f"HAL URL {text!r}: parameter {key!r} given twice")
            params[key] = value
        return cls(text, parts.scheme.lower(), parts.netloc, parts.path, params)

    def check_params(self, allowed: set[str]) -> None:
        """Refuse parameters the backend does not know (a typo must not pass silently)."""
        unknown = sorted(set(self.params) - allowed)
        if unknown:
            known = ", ".join(sorted(allowed)) or "none"
            raise HalError(f"HAL URL {self.text!r}: unknown parameter(s) {', '.join(unknown)} "
                           f"(known: {known})")

    def get_int(self, key: str, default: int, *, minimum: int | None = None,
                maximum: int | None = None) -> int:
        """An integer parameter, or ``default`` when absent."""
        raw = self.params.get(key)
        if raw is None:
            return default
        try:
            value = int(raw)
        except ValueError:
            raise HalError(f"HAL URL {self.text!r}: {key}={raw!r} is not an integer") from None
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise HalError(f"HAL URL {self.text!r}: {key}={value} is outside "
                           f"[{minimum}, {maximum}]")
        return value

    def get_float(self, key: str, default: float, *, minimum: float | None = None,
                  maximum: float | None = None) -> float:
        """A float parameter, or ``default`` when absent."""
        raw = self.params.get(key)
        if raw is None:
            return default
        try:
            value = float(raw)
        except ValueError:
            raise HalError(f"HAL URL {self.text!r}: {key}={raw!r} is not a number") from None
        if math.isnan(value) or (minimum is not None and value < minimum) or (
                maximum is not None and value > maximum):
            raise HalError(f"HAL URL {self.text!r}: {key}={value} is outside "
                           f"[{minimum}, {maximum}]")
        return value

    def get_bool(self, key: str, default: bool) -> bool:
        """A boolean parameter (1/0, true/false, yes/no, on/off)."""
        raw = self.params.get(key)
        if raw is None:
            return default
        lowered = raw.lower()
        if lowered in {"1", "true", "yes", "on"}:
            return True
        if lowered in {"0", "false", "no", "off"}:
            return False
        raise HalError(f"HAL URL {self.text!r}: {key}={raw!r} is not a boolean")

    def get_str(self, key: str, default: str, *, choices: set[str] | None = None) -> str:
        """A string parameter, optionally one of ``choices``."""
        value = self.params.get(key, default)
        if choices is not None and value not in choices:
            raise HalError(f"HAL URL {self.text!r}: {key}={value!r} is not one of "
                           f"{', '.join(sorted(choices))}")
        return value
