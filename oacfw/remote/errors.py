"""Errors of the remote-controller protocol (part of :mod:`oacfw.errors`' hierarchy)."""

from __future__ import annotations

from oacfw.errors import RunError


class RemoteError(RunError):
    """Something went wrong between oacfw and a controller in another process."""


class EndpointError(RemoteError):
    """An endpoint that is malformed, taken by another process, or where nobody listens."""


class PeerClosedError(RemoteError):
    """The other end closed the connection."""


class RemoteControllerError(RemoteError):
    """A remote controller (the client) failed: it crashed, hung, broke the protocol or
    sent a command outside the contract.  The run ends ``failed`` with this error.

    Attributes:
        client: the client's name and version from its WELCOME (before it: the command or
            endpoint it was reached by).
        step: the control step (``None`` before the episode: the handshake or reset).
        reason: what went wrong.
    """

    def __init__(self, client: str, step: int | None, reason: str):
        self.client, self.step, self.reason = client, step, reason
        where = "during the handshake" if step is None else f"at step {step}"
        super().__init__(f"remote controller {client} {where}: {reason}")


class ProtocolError(RemoteControllerError):
    """The client sent a message the protocol does not allow there (another protocol
    version, a wrong type or length, a malformed handshake)."""
