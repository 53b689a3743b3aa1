"""Controllers in other processes, in any language, over a versioned wire protocol.

* :mod:`oacfw.remote.wire`: the format (protocol version 1; docs/remote.md's table).
* :mod:`oacfw.remote.transport`: endpoints (``unix://``, loopback ``tcp://``) and channels.
* :mod:`oacfw.remote.link`: oacfw's end, used by the ``remote`` controller plugin.
* :mod:`oacfw.remote.server`: the Python SDK (:class:`Session`, :func:`serve`);
  :mod:`oacfw.remote.served` serves any installed oacfw controller
  (``python -m oacfw.remote serve --controller NAME``).

The C++ SDK is the header ``sdk/cpp/include/oacfw/remote.hpp``.
"""

from oacfw.remote.errors import (EndpointError, ProtocolError, RemoteControllerError,
                                 RemoteError)
from oacfw.remote.wire import PROTOCOL_VERSION

__all__ = ["PROTOCOL_VERSION", "Command", "EndpointError", "Kinematics", "ProtocolError",
           "RemoteControllerError", "RemoteError", "Session", "StepInput", "serve"]

#: the Python SDK's names, imported from :mod:`oacfw.remote.server` on first use: the
#: ``remote`` controller plugin needs only the errors, and every command that lists the
#: plugins imports it
_SERVER = ("Command", "Kinematics", "Session", "StepInput", "serve")


def __getattr__(name: str):
    if name in _SERVER:
        from oacfw.remote import server

        return getattr(server, name)
    raise AttributeError(f"module 'oacfw.remote' has no attribute {name!r}")
