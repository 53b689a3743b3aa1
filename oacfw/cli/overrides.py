"""Command-line overrides checked before Hydra composes a run: plugin names, and the
``+group=`` / ``group=`` syntax, each with a hint that works when followed.

A group with an entry in ``conf/config.yaml``'s defaults list (``plant``) is *changed*
with ``plant=<name>``; a group without one (``controller``, ``scenario``, ``experiment``)
is *added* with ``+controller=<name>``.  Hydra's own messages for the wrong form ("Could
not override", "Could not append") do not say which form is right.
"""

from __future__ import annotations

import difflib
import functools
import importlib.resources
import re
from collections.abc import Sequence
from pathlib import Path

from oacfw.errors import ConfigError, UnknownPluginError
from oacfw.registry import Registry

GROUPS = ("controller", "scenario", "plant")
INFO_FLAGS = ("--help", "-h", "--hydra-help", "--cfg", "-c", "--info", "-i", "--version")
#: Hydra's mutually exclusive modes, by flag
_MODES = {"-m": "multirun", "--multirun": "multirun", "--cfg": "cfg", "-c": "cfg",
          "--info": "info", "-i": "info", "--shell-completion": "shell", "-sc": "shell"}
_OVERRIDE = re.compile(r"^(\+{0,2})(controller|scenario|plant|experiment)=(.*)$")


@functools.cache
def defaulted_groups() -> dict[str, str]:
    """Groups in ``conf/config.yaml``'s defaults list -> their default choice."""
    import yaml  # (PyYAML, omegaconf's parser: a third of omegaconf's import time)

    text = importlib.resources.files("oacfw.conf").joinpath("config.yaml").read_text()
    out = {}
    for entry in (yaml.safe_load(text) or {}).get("defaults", []):
        if isinstance(entry, str) or entry is None:
            continue
        out.update({str(k): str(v) for k, v in dict(entry).items()})
    return out


def syntax(group: str) -> str:
    """How a user chooses ``group`` on the command line: ``plant=<name>`` or
    ``+controller=<name>``."""
    return f"{group}=<name>" if group in defaulted_groups() else f"+{group}=<name>"


def experiments() -> list[str]:
    """Names of the shipped experiment configs (``+experiment=<name>``)."""
    files = importlib.resources.files("oacfw.conf").joinpath("experiment").iterdir()
    return sorted(f.name[:-5] for f in files if f.name.endswith(".yaml"))


def chosen_experiments(argv: Sequence[str]) -> list[str]:
    """The shipped experiments that ``argv``'s ``+experiment=`` overrides name."""
    names = [n.strip() for a in argv if (m := _OVERRIDE.match(a)) and m[2] == "experiment"
             for n in m[3].split(",")]
    return [n for n in names if n in experiments()]


def sweep_experiment(name: str) -> bool:
    """Whether the shipped experiment ``name`` is a sweep (it sets sweeper parameters)."""
    import yaml

    text = importlib.resources.files("oacfw.conf").joinpath("experiment", f"{name}.yaml")
    cfg = yaml.safe_load(text.read_text()) or {}
    return bool(((cfg.get("hydra") or {}).get("sweeper") or {}).get("params"))


def presets(kind: str) -> set[str]:
    """Names of the YAML entries shipped in ``conf/<kind>/`` (plugin presets such as the
    suite's ``scenario/crossing_faults``): valid choices besides the plugin names."""
    folder = importlib.resources.files("oacfw.conf").joinpath(kind)
    if not folder.is_dir():
        return set()
    return {f.name[:-5] for f in folder.iterdir() if f.name.endswith(".yaml")}


def _unknown(kind: str, name: str, registry: Registry) -> UnknownPluginError:
    try:
        registry.get(kind, name)
    except UnknownPluginError as exc:
        err = UnknownPluginError(kind, name, exc.known, choose_with=syntax(kind))
        extra = exc.args[0].partition(" These entry points failed to load: ")[2]
        if extra:
            err.args = (f"{err.args[0]} These entry points failed to load: {extra}",)
        return err
    raise AssertionError("unreachable")


@functools.cache
def top_level_keys() -> tuple[str, ...]:
    """The top-level keys of ``conf/config.yaml`` (``seed``, ``metrics``, ...), without the
    defaults list."""
    import yaml  # as defaulted_groups: no omegaconf import before a run is composed

    text = importlib.resources.files("oacfw.conf").joinpath("config.yaml").read_text()
    return tuple(k for k in (yaml.safe_load(text) or {}) if k != "defaults")


_ADDED = re.compile(r"^(\+{1,2})([^=~]+?)=(.*)$")
_DIRS = ("hydra.run.dir", "hydra.sweep.dir", "hydra.sweep.subdir")


def _check_added_key(arg: str) -> None:
    """Refuse ``+key=...`` / ``++key=...`` whose top-level key oacfw does not know (Hydra
    adds any new key silently: ``+sed=3`` ran seed 0), with the closest known key."""
    m = _ADDED.match(arg)
    if not m:
        return
    plus, key, value = m.groups()
    top, _, rest = key.partition(".")
    top = top.split("@")[0].split("/")[0]
    groups = (*GROUPS, "experiment")
    known = (*top_level_keys(), *groups)
    if top in known or top == "hydra":
        return
    near = difflib.get_close_matches(top, known, 1, cutoff=0.5)
    hint = ""
    if near:
        tail = f".{rest}" if rest else ""
        use = (f"{near[0]}{tail}={value}" if near[0] not in groups or rest
               else syntax(near[0]).replace("<name>", value))
        hint = f" Did you mean {use}?"
    raise ConfigError(
        f"{arg}: {top!r} is not a key of oacfw's configuration, and '{plus}' would add it "
        f"unused.{hint} Top-level keys: {', '.join(top_level_keys())}; groups: "
        f"{', '.join(groups)}; a plugin's parameter is controller.<param>=..., "
        f"scenario.<param>=..., plant.<param>=... (`oacfw-plugins show <name>` lists them).")


def _check_dirs(arg: str) -> None:
    """Refuse an empty run or sweep directory (it would write into the current one), and
    one that is, or lies under, an existing file (Hydra's own mkdir would end in a
    traceback)."""
    key, sep, value = arg.lstrip("+").partition("=")
    if not (sep and key in _DIRS):
        return
    if value.strip() in ("", "''", '""', "null"):
        raise ConfigError(
            f"{arg}: {key} is empty, which would write into the current directory. Give a "
            f"directory ({key}=<path>) or leave the default, which is unique per run.")
    if "${" in value:  # an interpolation: Hydra resolves it
        return
    path = Path(value.strip("'\"")).expanduser()
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                what = "is a file" if p == path else f"lies under the file {p}"
                raise ConfigError(f"{arg}: {key} {what}, not a directory. Give a directory "
                                  f"({key}=<path>) or leave the default, which is unique per run.")
            return


def check_overrides(argv: Sequence[str], registry: Registry) -> None:
    """Reject unknown plugin names, the wrong ``+``/no-``+`` form and a missing
    controller/scenario before Hydra runs, with the override that would work.

    Raises:
        ConfigError: naming the override, the value and what to write instead.
        PluginDefinitionError: a chosen plugin whose parameter defaults do not validate.
    """
    modes = [a for a in argv if a.split("=")[0] in _MODES]
    if len({_MODES[a.split("=")[0]] for a in modes}) > 1:  # Hydra: a ValueError traceback
        raise ConfigError(f"{' and '.join(modes)}: Hydra takes one of -m/--multirun, "
                          f"--cfg, --info and --shell-completion at a time")
    given = set()
    for arg in argv:
        if not arg.startswith("-"):
            _check_dirs(arg)
            _check_added_key(arg)
        m = _OVERRIDE.match(arg)
        if not m:
            continue
        plus, kind, value = m.groups()
        given.add(kind)
        defaulted = kind in defaulted_groups()
        if plus == "+" and defaulted:
            raise ConfigError(
                f"{arg}: '{kind}' already has a default ({defaulted_groups()[kind]}); change "
                f"it without '+': {kind}={value}")
        if plus == "" and not defaulted:
            raise ConfigError(f"{arg}: '{kind}' has no default to change; add it with '+': "
                              f"+{kind}={value}")
        if "(" in value or "${" in value:  # sweep functions (choice, range...): Hydra checks
            continue
        for name in filter(None, (v.strip() for v in value.split(","))):
            if kind == "experiment":
                if name not in experiments():
                    near = difflib.get_close_matches(name, experiments(), 1)
                    hint = f" Did you mean +experiment={near[0]}?" if near else ""
                    raise ConfigError(f"Unknown experiment {name!r}.{hint} Known experiments "
                                      f"(conf/experiment/): {', '.join(experiments())}.")
            elif name in registry.names(kind):
                registry.get(kind, name)  # its defaults validate, else PluginDefinitionError
            elif name not in presets(kind):
                raise _unknown(kind, name, registry)
    info = any(a in INFO_FLAGS or a.startswith(("--info", "--cfg")) for a in argv)
    if "experiment" in given:  # an experiment config (conf/experiment/) chooses the plugins
        sweeps = [n for n in chosen_experiments(argv) if sweep_experiment(n)]
        if sweeps and not (info or {"-m", "--multirun"} & set(argv)):  # a run, no plugins
            raise ConfigError(
                f"+experiment={sweeps[0]} is a sweep (its runs are the sweeper's): run it "
                f"with -m, as in `oacfw -m {' '.join(argv)}`.")
        return  # Hydra checks the rest
    if info:
        return  # Hydra's help and config printing need no run
    for kind in ("controller", "scenario"):
        if kind not in given:
            known = ", ".join(registry.names(kind))
            raise ConfigError(f"No {kind} chosen. Add {syntax(kind)}; known {kind}s: {known}. "
                              "`oacfw --help` explains a run.")
