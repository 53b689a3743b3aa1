"""A third-party controller: the baseline with its task velocity scaled by a gain."""

from pydantic import Field

import oacfw
from oacfw.controller import QPController, QPControllerParams


class TinyParams(QPControllerParams):
    gain: float = Field(0.5, gt=0.0, le=1.0, description="task velocity scale [1]")


class TinyOAC(QPController):
    name = "tiny_oac"
    Params = TinyParams

    def avoid(self, ctx):
        ctx.xd *= self.params.gain


@oacfw.hookimpl
def oacfw_register_controllers(register):
    register(TinyOAC)
