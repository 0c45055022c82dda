"""What a campaign runs: one TrialSpec per index, drawn from (campaign seed, index) alone.

Each trial's random stream is numpy's default_rng([seed, index]), so trial i is the same
whichever engine, worker or order runs it, and a resumed campaign redraws exactly the trials
it skipped. The distribution:
- the object: tipdrake.campaign.objects (generated), or a catalogue object from a list;
- table friction 0.4-0.8 and finger friction 0.2-0.6 (effective pair values);
- eta log-uniform 0.02-0.7 (below the watchdog's floor it is raised, as `simulate` does);
  the controller mpc or constant, equally likely;
- with faults, half the trials get one, of a kind drawn equally from tipdrake.faults
  (F/T freeze, F/T spike of 5-40 N for 2-10 ms, tag dropout of 0.1-1 s, camera stall,
  table friction 0.5-0.9 of what tipping needs, a lost robot link), 0.5-6 s into the push.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from tipdrake.campaign.objects import CampaignObject, draw_object
from tipdrake.faults import FaultKind, InjectedFault

ETA_RANGE = (0.02, 0.7)
TABLE_FRICTION_RANGE = (0.4, 0.8)
FINGER_FRICTION_RANGE = (0.2, 0.6)
FAULT_PROBABILITY = 0.5
FAULT_DELAY_RANGE = (0.5, 6.0)  # s into the push
CONTROLLERS = ("mpc", "constant")
# A campaign trial is `simulate`'s, with settings that save time where it buys nothing
# (benchmarks/bench_campaign.py measures throughput and accuracy against the code the
# campaigns issue started from; docs/performance.md). The plant keeps the station's 1 ms
# step: light objects are not simulated faithfully at 2 ms.
# m, the fingertip ball's hydroelastic resolution hint (its model's is 4 mm)
FINGERTIP_MESH_M = 0.006
# m between the ball and the face at the start: a simulated face is where its model says
START_GAP_M = 0.003
HOLD_S = 0.5  # s still after the finger is home (the station's trial holds 1 s)


@dataclass(frozen=True)
class TrialSpec:
    """One campaign trial. `object` is a generated object, or None with `catalogue` set."""

    index: int
    seed: int  # the trial's simulation seed (sensor noise)
    table_friction: float
    fingertip_friction: float
    eta: float
    controller: str
    object: CampaignObject | None = None
    catalogue: str = ""
    fault: InjectedFault | None = None
    slide_fraction: float = math.nan  # SLIDE: the true table friction over the tipping need
    fingertip_mesh_m: float | None = FINGERTIP_MESH_M  # None: the tool model's own

    @property
    def object_name(self) -> str:
        return self.object.name if self.object is not None else self.catalogue

    def params(self) -> dict:
        """The flat columns a results row carries for this spec."""
        row = {
            "index": self.index,
            "seed": self.seed,
            "table_friction": self.table_friction,
            "fingertip_friction": self.fingertip_friction,
            "eta_requested": self.eta,
            "controller": self.controller,
            "fault": self.fault.kind.value if self.fault is not None else "none",
            "fault_delay_s": self.fault.delay_s if self.fault is not None else math.nan,
            "fingertip_mesh_m": math.nan
            if self.fingertip_mesh_m is None
            else self.fingertip_mesh_m,
        }
        if self.object is not None:
            row.update(self.object.params())
        else:
            row.update({"object": self.catalogue, "kind": "catalogue"})
        return row

    def to_dict(self) -> dict:
        return asdict(self)


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _draw_fault(rng: np.random.Generator) -> tuple[InjectedFault, float]:
    kinds = list(FaultKind)
    kind = kinds[int(rng.integers(len(kinds)))]
    delay = round(float(rng.uniform(*FAULT_DELAY_RANGE)), 3)
    if kind == FaultKind.FT_SPIKE:
        direction = rng.normal(size=3)
        direction = tuple(float(x) for x in direction / np.linalg.norm(direction))
        magnitude = round(float(rng.uniform(5.0, 40.0)), 2)
        duration = round(float(rng.uniform(0.002, 0.010)), 4)
        return InjectedFault(kind, delay, duration, magnitude, direction), math.nan
    if kind == FaultKind.TAG_DROPOUT:
        return InjectedFault(kind, delay, round(float(rng.uniform(0.1, 1.0)), 3)), math.nan
    if kind == FaultKind.SLIDE:
        return InjectedFault(kind, 0.0), round(float(rng.uniform(0.5, 0.9)), 3)
    return InjectedFault(kind, delay), math.nan


def draw_spec(seed: int, index: int, objects: tuple[str, ...] = (), faults: bool = False):
    """Trial `index` of the campaign with `seed`: a generated object unless `objects` names
    catalogue ones to draw from."""
    rng = np.random.default_rng([seed, index])
    if objects:
        obj, catalogue = None, objects[int(rng.integers(len(objects)))]
    else:
        obj, catalogue = draw_object(rng, f"campaign_{index:05d}"), ""
    table = round(float(rng.uniform(*TABLE_FRICTION_RANGE)), 3)
    finger = round(float(rng.uniform(*FINGER_FRICTION_RANGE)), 3)
    eta = round(_log_uniform(rng, *ETA_RANGE), 3)
    controller = CONTROLLERS[int(rng.integers(len(CONTROLLERS)))]
    fault, slide = None, math.nan
    if faults and rng.random() < FAULT_PROBABILITY:
        fault, slide = _draw_fault(rng)
    return TrialSpec(
        index=index,
        seed=int(rng.integers(2**31)),
        table_friction=table,
        fingertip_friction=finger,
        eta=eta,
        controller=controller,
        object=obj,
        catalogue=catalogue,
        fault=fault,
        slide_fraction=slide,
    )
