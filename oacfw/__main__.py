"""``python -m oacfw`` is the ``oacfw`` command."""

from oacfw.console import oacfw

oacfw()
