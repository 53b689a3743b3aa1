"""``python -m oacfw`` is the ``oacfw`` command."""

from oacfw.cli.app import _entry

_entry()
