"""Faults a simulated trial can be given, as data: what fails, when, and for how long.

A fault starts `delay_s` after the push begins (the controller entering PUSH), if the push
is still on then, because a safety promise is about what happens while the finger is loading
the object; a fault before contact is a different, easier case. No Drake here: campaigns
draw and log these, and tipdrake.systems.faults turns them into pass-through systems.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class FaultKind(str, enum.Enum):
    FT_FREEZE = "ft_freeze"  # the F/T stream repeats its last reading from then on
    FT_SPIKE = "ft_spike"  # a force spike of `magnitude` N for `duration_s`
    TAG_DROPOUT = "tag_dropout"  # the tag is not visible for `duration_s`
    CAMERA_STALL = "camera_stall"  # no new tilt frame from then on (the last one is held)
    SLIDE = "slide"  # the table's real friction is `magnitude`, below what the check assumed
    LINK_LOSS = "link_loss"  # the robot link is lost: no command reaches the arm, no feedback


WRENCH_FAULTS = (FaultKind.FT_FREEZE, FaultKind.FT_SPIKE)
TILT_FAULTS = (FaultKind.TAG_DROPOUT, FaultKind.CAMERA_STALL)
LINK_FAULTS = (FaultKind.LINK_LOSS,)


@dataclass(frozen=True)
class InjectedFault:
    """One fault. duration_s is inf for faults that last (a freeze, a stall). For FT_SPIKE
    `direction` is the unit force direction in the sensor frame; for SLIDE `magnitude` is
    the true table friction (the scenario's stays what the operator believes)."""

    kind: FaultKind
    delay_s: float = 0.0
    duration_s: float = math.inf
    magnitude: float = 0.0
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", FaultKind(self.kind))
        if not (self.delay_s >= 0 and self.duration_s > 0):
            raise ValueError(f"a fault needs delay_s >= 0 and duration_s > 0, got {self}")
