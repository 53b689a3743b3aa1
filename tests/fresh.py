"""Code run in a fresh interpreter (this one's), for what importing or calling something
loads: a test's own process has long imported everything."""

from __future__ import annotations

import subprocess
import sys

#: defined before the code runs: ``loaded(*names)``, the modules ``names`` (and their
#: submodules) that are loaded -- not those :mod:`oacfw._lazy` only put in ``sys.modules``
#: to be loaded at their first use
_PRELUDE = '''import sys
def loaded(*names):
    return sorted(m for m, mod in list(sys.modules.items())
                  if any(m == n or m.startswith(n + ".") for n in names)
                  and type(mod).__name__ != "_LazyModule")
'''


def run_fresh(code: str, timeout: float = 120.0) -> str:
    """Run ``code`` in a new interpreter, after :data:`_PRELUDE`; its standard output. The
    test fails, with the interpreter's standard error, when it exits non-zero."""
    proc = subprocess.run([sys.executable, "-c", _PRELUDE + code], capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout
