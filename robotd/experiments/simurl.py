"""The simulator URL of an experiment: the config's ``[hal] url`` and the protocol's own keys.

A researcher varies the simulated world through ``[hal] url`` (``sim://pbig?noise=0&slip=0``,
docs/simulator.md) as for ``robotd run``; an experiment keeps those and sets only what its
protocol fixes (the seed, the battery, its drain).  A config for the robot (``serial://...``)
is fine too: its vision and learning sections apply, its HAL does not (the experiments run in
the simulator), and a warning says so.
"""

from __future__ import annotations

import logging
from urllib.parse import urlencode

from robotd.config import Config
from robotd.errors import ConfigError, HalError
from robotd.hal.url import HalUrl

log = logging.getLogger(__name__)


def experiment_url(config: Config, **fixed: object) -> str:
    """``sim://pbig?...`` with the config's simulator parameters and ``fixed`` over them."""
    try:
        url = HalUrl.parse(config.hal.url)
    except HalError as exc:
        raise ConfigError(f"[hal] url: {exc}") from None
    params: dict[str, str] = {}
    if url.scheme == "sim":
        params.update(url.params)
    else:
        log.warning("[hal] url = %s is not the simulator: the experiment runs on sim://pbig "
                    "with the simulator's defaults", config.hal.url)
    replaced = sorted(k for k, v in fixed.items() if k in params and params[k] != str(v))
    if replaced:
        log.warning("[hal] url: the experiment sets %s itself (its protocol)", ", ".join(replaced))
    params.update({key: str(value) for key, value in fixed.items()})
    ordered = {key: params[key] for key in fixed} | params  # the protocol's first, for reading
    return "sim://pbig?" + urlencode(ordered)
