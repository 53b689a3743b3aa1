"""``python -m oacfw`` is the ``oacfw`` command."""

from oacfw.cli import _entry

_entry()
