"""oacfw's own ``--help`` and ``--version``, and the one-time report of plugins that
failed to load, for every command that lists plugins.

The help text is generated: the groups list the installed plugins, the top-level keys and
their comments come from the shipped ``conf/config.yaml``.
"""

from __future__ import annotations

import importlib.resources
import re
import sys
import warnings

import oacfw
from oacfw.errors import PluginLoadWarning
from oacfw.cli.overrides import defaulted_groups, experiments, syntax
from oacfw.registry import Registry, default_registry

_TOP_KEY = re.compile(r"^([a-z_]+):\s*(\S+)\s*(?:#\s*(.*))?$")


def load_registry(prog: str) -> Registry:
    """The plugin registry, with plugins that failed to load, registered nothing or clash
    reported once on stderr as ``<prog>: warning: ...`` (never a bare UserWarning or a
    traceback).  A clashing name is unusable (naming both origins); the others work.

    Args:
        prog: the command's name, for the message.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PluginLoadWarning)
        registry = default_registry()
    for line in registry.problems():
        print(f"{prog}: warning: {line}", file=sys.stderr)
    return registry


def top_level_keys() -> list[tuple[str, str, str]]:
    """``(key, default, comment)`` of each top-level run key of ``conf/config.yaml``."""
    text = importlib.resources.files("oacfw.conf").joinpath("config.yaml").read_text()
    return [m.groups("") for m in map(_TOP_KEY.match, text.splitlines()) if m]


def main_help(registry: Registry) -> str:
    """The text of ``oacfw --help``."""
    groups = []
    for kind in ("controller", "scenario", "plant"):
        names = registry.names(kind)
        default = defaulted_groups().get(kind)
        shown = ", ".join(f"{n} (default)" if n == default else n for n in names)
        groups.append(f"  {syntax(kind):20s} {shown or '(none installed)'}")
    groups.append(f"  {'+experiment=<name>':20s} {', '.join(experiments())}")
    keys = [f"  {k + '=' + v:22s} {c}" for k, v, c in top_level_keys()]
    metrics = ", ".join(registry.names("metric"))
    return f"""\
oacfw {oacfw.__version__} - run object-aware controllers on benchmark scenarios and score them

A run: one controller drives the Panda through one scenario on one plant, for the
scenario's duration at control_rate_hz. Every control step is recorded (trace.npz), the
metrics are computed from the trace, and result.json is written into the run directory
(outputs/<time>_<controller>_<scenario>/). With -m (Hydra multirun) every combination of
comma-separated choices runs, and the sweep directory gets leaderboard.{{md,csv,html}}.

usage:
  oacfw +controller=<name> +scenario=<name> [plant=<name>] [key=value ...]
  oacfw -m +controller=<a>,<b> +scenario=<x>,<y> [key=value ...]   a sweep
  oacfw -m +experiment=paper                                       the paper's experiments

config groups (the installed plugins; `oacfw-plugins show <name>` lists parameters):
{chr(10).join(groups)}
  <group>.<param>=<value>  a plugin parameter, e.g. controller.rho=0.3 scenario.duration=5

top-level keys ({importlib.resources.files("oacfw.conf").joinpath("config.yaml")}):
{chr(10).join(keys)}
  metrics installed: {metrics}

examples:
  oacfw +controller=flacco +scenario=drdo
  oacfw +controller=ding +scenario=srdo plant=pybullet controller.d_r=0.15
  oacfw +controller=baseline +scenario=drdo seed=3 hydra.run.dir=out/x
  oacfw -m +controller=baseline,flacco +scenario=srdo,drdo scenario.duration=5
  oacfw -m +experiment=paper hydra/launcher=joblib hydra.launcher.n_jobs=2

exit codes:
  0  every run completed (or was ended by the plant, e.g. a self-collision)
  1  a run failed (its result.json says where; the others are still written), one of
     its metrics could not be computed (printed), or its directory cannot be written
  2  the configuration was invalid (nothing ran; the message names the field), or the
     run or sweep directory holds another run or sweep
  130  interrupted with Ctrl-C (the interrupted run's trace so far and result are kept)
  141  the output's reader stopped reading (e.g. piped into head): it ends quietly, as
       Unix tools do; what it wrote to files is kept

more:
  oacfw --version          oacfw, Python and the plugin distributions
  oacfw --hydra-help       Hydra's own help (launchers, sweepers, --cfg, --info)
  oacfw --cfg job ...      print the composed configuration without running
  oacfw show <run>         every metric of a run, grouped, with units and directions
  oacfw-view <run> --open  the run's 3-D replay in a browser (view=true: every run's)
  oacfw-plugins --help     list, show and check the installed plugins
  oacfw-leaderboard --help tables and figures from any run or sweep directories

docs (installed with oacfw; in a clone also README.md and docs/):
{chr(10).join(docs_listing())}
  python -m pydoc oacfw.trace    a run's trace.npz: every column, its shape and unit
  python -m pydoc oacfw.testing  the conformance checks (oacfw-plugins check <name>)
"""


def guide(name: str) -> str:
    """The installed path of the guide ``name`` (e.g. ``"plugins.md"``; ``oacfw.docs``)."""
    return str(importlib.resources.files("oacfw.docs").joinpath(name))


def docs_listing() -> list[str]:
    """One line per installed guide: its path and its title (the first ``# `` line)."""
    docs = importlib.resources.files("oacfw.docs")
    lines = []
    for f in sorted((f for f in docs.iterdir() if f.name.endswith(".md")),
                    key=lambda f: (f.name != "plugins.md", f.name)):
        title = next((ln[2:].strip() for ln in f.read_text().splitlines()
                      if ln.startswith("# ")), "")
        lines.append(f"  {f}  {title}")
    return lines


def version_text(registry: Registry) -> str:
    """The text of ``oacfw --version``: oacfw, Python, and each plugin distribution."""
    dists = sorted({(s.distribution, s.version) for s in registry if s.distribution})
    plugins = ", ".join(f"{d} {v}" for d, v in dists) or "none"
    py = sys.version.split()[0]
    return f"oacfw {oacfw.__version__} (Python {py}; plugin distributions: {plugins})"
