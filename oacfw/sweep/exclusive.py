"""Sweeps of plants that drive exclusive hardware run one job at a time, whatever the launcher.

A plant declares ``exclusive_hardware = True`` (:class:`oacfw.plant.Plant`; the Franka
plant does: one robot runs one episode at a time).  The sweeper ``hydra/sweeper=oacfw``
(oacfw's default) composes one job per override shape of each batch before launching it
(its early check, :func:`oacfw.sweep.compose.representatives`); when one of them selects
such a plant, it hands the launcher one job per launch, so no launcher (basic, joblib,
``oacfw_joblib``, Ray, submitit) ever has two of them in flight.  The plant's own lock
(one per robot address, on the machine that runs the episode) refuses any episode that
overlaps another all the same, e.g. with ``hydra/sweeper=basic`` (Hydra's own sweeper,
which launches whole batches).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from oacfw.registry import default_registry


def exclusive_plant(cfg: Any) -> str | None:
    """The name of the plant a composed job config selects when that plant drives
    exclusive hardware, else ``None`` (also when it names no installed plant: the job
    then fails with its own clear error)."""
    plant = cfg.get("plant") if hasattr(cfg, "get") else None
    name = plant.get("name") if plant is not None and hasattr(plant, "get") else None
    if not isinstance(name, str):
        return None
    registry = default_registry()
    if name not in registry.names("plant"):
        return None
    cls = registry.get("plant", name, check_defaults=False).cls  # its run checks the rest
    return name if getattr(cls, "exclusive_hardware", False) else None


def exclusive_plants(cfgs: Iterable[Any]) -> list[str]:
    """The distinct exclusive-hardware plants (:func:`exclusive_plant`) of ``cfgs``, sorted."""
    return sorted({n for n in map(exclusive_plant, cfgs) if n is not None})
