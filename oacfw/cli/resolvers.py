"""OmegaConf resolvers used by oacfw's configs.

``${oacfw_installed:controller,baseline,flacco,...}`` (:func:`installed`) lets a sweep run the
plugins that exist; ``${oacfw_stamp:}`` (:func:`stamp`) names the default run and sweep
directories uniquely.  Registered on import (by :mod:`oacfw.cli.app` and the sweep callback).
"""

from __future__ import annotations

import datetime as _dt
import logging
import uuid

from omegaconf import OmegaConf

log = logging.getLogger("oacfw")


def installed(kind: str, *names: str) -> str:
    """``${oacfw_installed:controller,baseline,flacco,...}``: the comma-joined subset of
    ``names`` registered as plugins of ``kind`` (in the given order); the others are
    logged as missing.  Used in sweeper parameters so that a sweep runs what exists; the
    leaderboard then lists the absent ones as ``missing`` (``expected_controllers``)."""
    from oacfw.registry import default_registry

    reg = default_registry()
    have = set(reg.names(kind))
    keep = [n for n in names if n in have]
    missing = [n for n in names if n not in have]
    if missing:
        log.warning("oacfw: %s(s) not installed, not run: %s", kind, ", ".join(missing))
    if not keep:
        raise ValueError(f"none of the {kind}s {', '.join(names)} is installed")
    return ",".join(keep)


def stamp() -> str:
    """``${oacfw_stamp:}``: local time to the microsecond plus 8 random hex digits, e.g.
    ``2026-12-15_20-31-07.123456_1f0c9a2e``: unique for runs started in the same second or
    in parallel.  Cached per config (like Hydra's ``${now:}``), so every job of one sweep
    sees the same value."""
    return _dt.datetime.now().strftime("%Y-%m-%d_%H-%M-%S.%f") + "_" + uuid.uuid4().hex[:8]


if not OmegaConf.has_resolver("oacfw_stamp"):
    OmegaConf.register_new_resolver("oacfw_stamp", stamp, use_cache=True)
if not OmegaConf.has_resolver("oacfw_installed"):
    OmegaConf.register_new_resolver("oacfw_installed", installed)

