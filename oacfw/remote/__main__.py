"""``python -m oacfw.remote serve``: serve a controller over the remote protocol.

    python -m oacfw.remote serve --controller flacco --endpoint unix:///tmp/flacco.sock
    python -m oacfw.remote serve --session mypkg.mylaw:MyLaw --endpoint tcp://127.0.0.1:5555

Without ``--endpoint`` it listens on ``$OACFW_REMOTE_ENDPOINT`` (set by oacfw when it
starts the client itself: ``controller.command=...``).  Exit codes: 0 after SIGTERM or
``--sessions`` sessions; 2 a bad argument, an unknown controller or a taken endpoint.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from oacfw._argtypes import number
from oacfw.errors import OacfwError
from oacfw.remote.link import ENDPOINT_ENV

PROG = "python -m oacfw.remote"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Serve a controller to oacfw's "
                                "+controller=remote over the remote protocol (docs/remote.md).")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("serve", help="listen and serve one controller instance per connection")
    what = s.add_mutually_exclusive_group(required=True)
    what.add_argument("--controller", metavar="NAME", help="an installed oacfw controller")
    what.add_argument("--session", metavar="MODULE:CLASS",
                      help="an oacfw.remote.Session subclass")
    s.add_argument("--endpoint", default=os.environ.get(ENDPOINT_ENV),
                   help=f"unix:///path or tcp://127.0.0.1:PORT (default ${ENDPOINT_ENV})")
    s.add_argument("--spin-us", type=number(ge=0.0, le=1e6), default=0.0, metavar="US",
                   help="after each reply, busy-poll this long [us] for the next step "
                        "before blocking: a lower round trip for a core kept busy "
                        "(default 0: block at once)")
    s.add_argument("--sessions", type=number(int, ge=1), default=None,
                   help="exit after this many sessions (default: serve until SIGTERM)")
    return p


def _session_class(spec: str):
    module, sep, name = spec.partition(":")
    if not sep:
        raise OacfwError(f"--session {spec!r}: expected MODULE:CLASS")
    return getattr(importlib.import_module(module), name)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from oacfw.remote.server import serve

    if not args.endpoint:
        print(f"{PROG}: error: no --endpoint and ${ENDPOINT_ENV} is not set", file=sys.stderr)
        return 2
    try:
        if args.controller:
            from oacfw.remote.served import served_controller

            factory = served_controller(args.controller)
        else:
            factory = _session_class(args.session)
        label = args.controller or args.session
        serve(factory, args.endpoint, max_sessions=args.sessions, spin_s=args.spin_us * 1e-6,
              on_ready=lambda ep: print(f"{PROG}: serving {label} at {ep.text}",
                                        file=sys.stderr, flush=True))
    except (OacfwError, ImportError, AttributeError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
