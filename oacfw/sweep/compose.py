"""Hydra composition at sweep scale: the same configs, composed without redoing what every
job of a sweep shares.

Hydra composes every job of a sweep twice (once in the sweeper, to fail early, and once
where the job runs), and every composition re-reads and re-parses the same YAML files and
deep-copies the whole ConfigStore.  On a 2 GHz core that is ~120 ms per composition, more
than a short run takes.  Three levers, all leaving what is composed unchanged (tested by
comparing composed configs with Hydra's own):

* :class:`SharedConfigRepository`: a config repository whose loaded config files are cached
  for the life of the process (Hydra caches them for one composition only) and whose
  deep copy (Hydra copies the repository for every composition) is shallow.  The cache lives
  at module level, so a launcher's worker process keeps it from one job to the next.
* :func:`representatives`: one job per distinct *shape* of overrides for the sweeper's early
  check.  Jobs that differ only in the values of plain keys (``seed=0..99``) compose the
  same way; a group choice (``+controller=flacco``), a ``hydra.*`` key or a different set
  of keys makes a new shape.
* :class:`SweepConfigLoader`: where the jobs run, the first job of each shape is composed
  by Hydra in full and later ones are copies of it with their own values applied (~5 ms
  instead of ~100 ms).

The Hydra sweeper ``hydra/sweeper=oacfw`` (``hydra_plugins/oacfw_sweeper``, the default in
``conf/config.yaml``) applies all three; it is Hydra's basic sweeper otherwise.  This module
never imports ``hydra_plugins``: the plugins import it (the CLI registers them with Hydra).
"""

from __future__ import annotations

import copy
import dataclasses
import os
import pickle
from collections.abc import Callable, Sequence
from typing import Any

from hydra._internal.config_loader_impl import ConfigLoaderImpl, get_overrides_dirname
from hydra._internal.config_repository import ConfigRepository
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import OverrideType
from hydra.plugins.config_source import ConfigResult
from omegaconf import DictConfig, OmegaConf, open_dict

#: loaded config files of this process: (config sources, config path) -> result
_CACHE: dict[tuple, ConfigResult | None] = {}


def _sources_key(sources: Sequence[Any]) -> tuple:
    return tuple((type(s).__name__, s.provider, s.path) for s in sources)


class SharedConfigRepository(ConfigRepository):
    """Hydra's config repository with a per-process cache of loaded config files.

    A cached result is handed out as a deep copy (Hydra mutates what it loads while it
    composes, as it does with a ConfigStore node).  The cache key includes the list of
    config sources, so a job that changes ``hydra.searchpath`` loads from its own sources.
    The config files of one sweep are read once per process: editing a YAML file while a
    sweep runs does not change the sweep.
    """

    def __init__(self, base: ConfigRepository) -> None:  # noqa: D107 (wraps a repository)
        self.sources = list(base.sources)

    def __deepcopy__(self, memo: dict) -> SharedConfigRepository:
        # Hydra copies the repository so that initialize_sources() cannot change the
        # original: a new list of the same (stateless) sources is enough for that
        return SharedConfigRepository(self)

    def load_config(self, config_path: str) -> ConfigResult | None:
        key = (_sources_key(self.sources), config_path)
        if key not in _CACHE:
            _CACHE[key] = super().load_config(config_path)
        return copy.deepcopy(_CACHE[key])


def share_composition(config_loader: Any) -> None:
    """Make ``config_loader`` (Hydra's ``ConfigLoaderImpl``) compose through a
    :class:`SharedConfigRepository` and compose a sweep's jobs as a
    :class:`SweepConfigLoader`; a no-op if it already does or is of another kind."""
    repo = getattr(config_loader, "repository", None)
    if type(repo) is ConfigRepository:
        config_loader.repository = SharedConfigRepository(repo)
    if type(config_loader) is ConfigLoaderImpl:
        # the same object (Hydra and the launcher hold it), composing as the subclass
        config_loader.__class__ = SweepConfigLoader


#: composed sweep configs of this process, one per shape of overrides (the last few),
#: pickled: unpickling a composed config (~230 nodes) takes 2 ms, a deep copy 12 ms
_TEMPLATES: dict[tuple, bytes] = {}
_MAX_TEMPLATES = 32


class SweepConfigLoader(ConfigLoaderImpl):
    """Hydra's config loader composing a sweep's jobs from one composition per shape.

    ``load_sweep_config`` is where a launcher composes each job.  The first job of each
    override shape (:func:`_shape` with scalar values) is composed by Hydra, in full, and
    kept (per process, like the loaded files); a later job of that shape -- the same group
    choices and ``hydra.*`` overrides, other scalar values of the same plain keys
    (``seed=3``) -- is a copy of it with this job's values applied by Hydra's own
    ``_apply_overrides_to_config`` and the fields Hydra derives from the overrides
    (``hydra.overrides.task``, ``hydra.job.override_dirname``) and from the process
    (``hydra.runtime.cwd``, ``hydra.job.env_set``) set as Hydra sets them.  A composition
    takes ~100 ms on a 2 GHz core, the copy ~5 ms.  Values of plain keys never change the
    defaults list (Hydra's defaults may interpolate only group choices), so the copy equals
    what Hydra composes (tested); any other override (a list or dict value, a deletion, a
    sweep) is composed in full.
    """

    def load_sweep_config(self, master_config: DictConfig,
                          sweep_overrides: list[str]) -> DictConfig:  # noqa: D102
        overrides = list(master_config.hydra.overrides.hydra) + list(sweep_overrides)
        parsed = OverridesParser.create().parse_overrides(overrides)
        name = master_config.hydra.job.config_name
        key = (name, _shape(parsed, self.repository.group_exists, scalars=True))
        template = _TEMPLATES.get(key)
        if template is None:
            cfg = super().load_sweep_config(master_config, sweep_overrides)
            if len(_TEMPLATES) >= _MAX_TEMPLATES:
                _TEMPLATES.pop(next(iter(_TEMPLATES)))
            # cloudpickle: a structured config's class may be one Hydra's plugin scan made
            # anew (not the module's: plain pickle refuses it), which it pickles by value
            from oacfw.sweep.launch import cloudpickle

            _TEMPLATES[key] = cloudpickle().dumps(cfg, protocol=pickle.HIGHEST_PROTOCOL)
            return cfg
        cfg = pickle.loads(template)  # a copy: what OmegaConf pickles for other processes
        is_group = self.repository.group_exists
        values = [dataclasses.replace(ov, type=OverrideType.FORCE_ADD) if ov.is_add() else ov
                  for ov in parsed if _is_value(ov, is_group)]
        # what Hydra applies last, with its errors; + on a key the template holds is ++
        ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
        app = [ov for ov in parsed if not ov.is_hydra_override()]
        task = cfg.hydra.overrides.task
        for i, ov in enumerate(app):
            task[i] = ov.input_line
        with open_dict(cfg.hydra):
            for env_key in cfg.hydra.job.env_copy:
                cfg.hydra.job.env_set[env_key] = os.environ[env_key]
        cfg.hydra.runtime.cwd = os.getcwd()
        dirname = cfg.hydra.job.config.override_dirname
        cfg.hydra.job.override_dirname = get_overrides_dirname(
            overrides=app, kv_sep=dirname.kv_sep, item_sep=dirname.item_sep,
            exclude_keys=dirname.exclude_keys)
        OmegaConf.copy_cache(from_config=master_config, to_config=cfg)
        return cfg


def _is_value(ov: Any, is_group: Callable[[str], bool]) -> bool:
    """Whether override ``ov`` only sets the value of a plain key: its value does not change
    what is composed (a group choice, a ``hydra.*`` key, which Hydra validates against its
    schema, or a deletion do)."""
    key = ov.key_or_group
    return not (ov.package is not None or key.startswith("hydra") or is_group(key)
                or ov.is_delete())


def _shape(parsed: Sequence[Any], is_group: Callable[[str], bool],
           scalars: bool = False) -> tuple:
    """The shape of parsed overrides: each one's type and key, and its input line unless it
    only sets a plain key's value (with ``scalars``: a plain key's scalar value)."""
    shape = []
    for ov in parsed:
        keep = not _is_value(ov, is_group)
        if scalars and not keep:
            value = ov.value()
            keep = not (value is None or isinstance(value, (bool, int, float, str)))
        shape.append((ov.type.name, ov.key_or_group, ov.package,
                      ov.input_line if keep else None))
    return tuple(shape)


def representatives(batch: Sequence[Sequence[str]],
                    is_group: Callable[[str], bool]) -> list[Sequence[str]]:
    """The first job of every distinct override shape in ``batch``, in order.

    Args:
        batch: the jobs' override lists, as the sweeper made them.
        is_group: whether a key names a config group (``repository.group_exists``).
    """
    seen: set[tuple] = set()
    out = []
    parse = OverridesParser.create().parse_overrides
    for overrides in batch:
        shape = _shape(parse(list(overrides)), is_group)
        if shape not in seen:
            seen.add(shape)
            out.append(overrides)
    return out
