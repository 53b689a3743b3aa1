"""Python sessions the remote-protocol tests serve (in a thread, or in their own process
with ``python -m oacfw.remote serve --session tests.remote_clients:NAME``)."""

from __future__ import annotations

import os
import time

import numpy as np

from oacfw.remote import Command, Session, StepInput


class Hold(Session):
    """qd = 0; misbehaves at step ``params["at"]`` as ``params["fault"]`` says."""

    name, version = "hold", "1.0"

    def step(self, inp: StepInput, out: Command) -> None:
        fault, at = self.params.get("fault"), self.params.get("at", -1)
        if fault == "slow" and inp.step in at:
            time.sleep(0.003)  # 3 ms: three 1 ms periods
        elif inp.step == at:
            if fault == "crash":
                os._exit(3)
            if fault == "hang":
                time.sleep(30.0)
            if fault == "nan":
                out.qd[2] = np.nan
                return
            if fault == "raise":
                raise RuntimeError("the law diverged")
        out.qd[:] = 0.0
