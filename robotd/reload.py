"""What a SIGHUP may change in a running daemon, and what needs a restart.

A robot is tuned while it runs (the colour ranges under new lighting, the telemetry rates,
the tick rate), so those keys take effect at the reload.  The rest cannot change under a
running daemon: the devices and sockets are open, and the learned tables are tied to the state
and action spaces (the filter edges, the primitive actions, the ASM's patterns): a new value
there would be refused with the tables at the next start, or mean nothing until then.  Those
keep their running values, and the reload says which changed (a log warning and an event), so
an operator never believes a change took effect that did not.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from robotd.config import Config
from robotd.errors import ConfigError

#: the keys of each section a reload applies (None: every key of the section)
LIVE_KEYS: dict[str, frozenset[str] | None] = {
    "tick": None,
    "log": None,
    "run": frozenset({"episode_timeout_s"}),
    "telemetry": frozenset({"rates_hz"}),
    "control": frozenset({"authorized_keys_dir"}),
    # the colour ranges and the mask clean-up; a new set of object labels is a new state space
    "vision": frozenset({"objects", "cleanup", "open_kernel_px"}),
}


def _is_live(section: str, key: str, old: Any, new: Any) -> bool:
    live = LIVE_KEYS.get(section, frozenset())
    if live is not None and key not in live:
        return False
    if section == "vision" and key == "objects":
        return set(old) == set(new)  # new ranges for the same labels
    return True


def plan_reload(running: Config, new: Config) -> tuple[Config, list[str]]:
    """The config to run on after a reload, and the changed keys that need a restart.

    The result has ``new``'s value for every live key and ``running``'s for every other.
    Raises :class:`ConfigError` if that mixture is not a valid config.
    """
    sections: dict[str, Any] = {}
    kept: list[str] = []
    for section_field in dataclasses.fields(Config):
        name = section_field.name
        old_section, new_section = getattr(running, name), getattr(new, name)
        if old_section == new_section:
            sections[name] = old_section
            continue
        live: dict[str, Any] = {}
        for key_field in dataclasses.fields(old_section):
            key = key_field.name
            old_value, new_value = getattr(old_section, key), getattr(new_section, key)
            if old_value == new_value:
                continue
            if _is_live(name, key, old_value, new_value):
                live[key] = new_value
            else:
                kept.append(f"[{name}] {key}")
        try:
            sections[name] = dataclasses.replace(old_section, **live)
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"[{name}]: the new values do not fit the running ones that "
                              f"need a restart ({exc})") from None
    return Config(**sections), kept
