"""A campaign's plan: trial i depends on (seed, i) alone, so engines, workers and resumes
agree, and the draws cover the documented ranges."""

import dataclasses
import math

from tipdrake.campaign.plan import (
    ETA_RANGE,
    FINGER_FRICTION_RANGE,
    TABLE_FRICTION_RANGE,
    draw_spec,
)
from tipdrake.faults import FaultKind


def test_a_trial_is_the_same_whoever_draws_it_and_in_any_order():
    forward = [draw_spec(5, i, (), True) for i in range(30)]
    backward = [draw_spec(5, i, (), True) for i in reversed(range(30))][::-1]
    assert forward == backward
    assert draw_spec(6, 0, (), True) != forward[0]
    assert len({s.seed for s in forward}) == 30


def test_draws_cover_the_ranges_and_half_get_a_fault():
    specs = [draw_spec(1, i, (), True) for i in range(400)]
    for s in specs:
        assert ETA_RANGE[0] <= s.eta <= ETA_RANGE[1]
        assert TABLE_FRICTION_RANGE[0] <= s.table_friction <= TABLE_FRICTION_RANGE[1]
        assert FINGER_FRICTION_RANGE[0] <= s.fingertip_friction <= FINGER_FRICTION_RANGE[1]
    faulted = [s for s in specs if s.fault is not None]
    assert 0.4 < len(faulted) / len(specs) < 0.6
    assert {s.fault.kind for s in faulted} == set(FaultKind)
    assert {s.object.kind for s in specs} == {"box", "cylinder", "l_shape", "insert"}
    assert {s.controller for s in specs} == {"mpc", "constant"}
    assert min(s.eta for s in specs) < 0.03  # eta reaches down to where the floor acts
    for s in faulted:
        if s.fault.kind == FaultKind.SLIDE:
            assert 0.5 <= s.slide_fraction <= 0.9
        else:
            assert math.isnan(s.slide_fraction) and s.fault.delay_s >= 0.5


def test_without_faults_no_trial_gets_one_and_catalogue_lists_are_honoured():
    specs = [draw_spec(2, i, ("box", "heart")) for i in range(40)]
    assert all(s.fault is None and s.object is None for s in specs)
    assert {s.catalogue for s in specs} == {"box", "heart"}
    row = specs[0].params()
    assert row["object"] in ("box", "heart") and row["kind"] == "catalogue"
    assert row["fault"] == "none" and math.isnan(row["fault_delay_s"])


def test_params_are_flat_columns():
    spec = draw_spec(3, 4, (), True)
    row = spec.params()
    assert all(isinstance(v, (int, float, str)) for v in row.values())
    assert row["index"] == 4 and row["eta_requested"] == spec.eta
    assert math.isnan(dataclasses.replace(spec, fingertip_mesh_m=None).params()["fingertip_mesh_m"])
