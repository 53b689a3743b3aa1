"""Hydra composition at sweep scale: the same configs, composed without redoing what every
job of a sweep shares.

Hydra composes every job of a sweep twice (once in the sweeper, to fail early, and once
where the job runs), and every composition re-reads and re-parses the same YAML files and
deep-copies the whole ConfigStore.  On a 2 GHz core that is ~120 ms per composition, more
than a short run takes.  Two levers, both leaving what is composed unchanged (tested by
comparing composed configs with Hydra's own):

* :class:`SharedConfigRepository`: a config repository whose loaded config files are cached
  for the life of the process (Hydra caches them for one composition only) and whose
  deep copy (Hydra copies the repository for every composition) is shallow.  The cache lives
  at module level, so a launcher's worker process keeps it from one job to the next.
* :func:`representatives`: one job per distinct *shape* of overrides for the sweeper's early
  check.  Jobs that differ only in the values of plain keys (``seed=0..99``) compose the
  same way; a group choice (``+controller=flacco``), a ``hydra.*`` key or a different set
  of keys makes a new shape.  Every job is still composed, in full, where it runs.

The Hydra sweeper ``hydra/sweeper=oacfw`` (``hydra_plugins/oacfw_sweeper``, the default in
``conf/config.yaml``) applies both; it is Hydra's basic sweeper otherwise.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from typing import Any

from hydra._internal.config_repository import ConfigRepository
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.plugins.config_source import ConfigResult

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
    :class:`SharedConfigRepository`; a no-op if it already does or is of another kind."""
    repo = getattr(config_loader, "repository", None)
    if type(repo) is ConfigRepository:
        config_loader.repository = SharedConfigRepository(repo)


def _shape(overrides: Sequence[str], is_group: Callable[[str], bool]) -> tuple:
    parsed = OverridesParser.create().parse_overrides(list(overrides))
    shape = []
    for ov in parsed:
        key = ov.key_or_group
        # a group choice or a hydra.* key changes what is composed (hydra.* is validated
        # against Hydra's schema); a plain key's value does not
        keep_value = ov.package is not None or key.startswith("hydra") or is_group(key)
        shape.append((ov.type.name, key, ov.package,
                      ov.input_line if keep_value else None))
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
    for overrides in batch:
        shape = _shape(overrides, is_group)
        if shape not in seen:
            seen.add(shape)
            out.append(overrides)
    return out


def register_plugins() -> None:
    """Make ``hydra/sweeper=oacfw`` and ``hydra/launcher=oacfw_joblib`` known to Hydra in
    this process.

    Hydra finds plugins by walking the ``hydra_plugins`` namespace package, which an
    editable install (``pip install -e .``, a path hook) hides from it; importing the module
    stores its config and :meth:`Plugins.register` adds the class, so the plugins work
    however oacfw was installed.
    """
    from hydra.core.plugins import Plugins

    plugins = Plugins.instance()  # first: its scan re-executes the modules it finds
    from hydra_plugins.oacfw_launcher.oacfw_launcher import OacfwJoblibLauncher
    from hydra_plugins.oacfw_sweeper.oacfw_sweeper import OacfwSweeper

    plugins.register(OacfwSweeper)
    plugins.register(OacfwJoblibLauncher)
