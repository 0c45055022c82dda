"""Test tiers: `python -m pytest -m "not slow"` is the fast tier (pure numerics, single
Drake systems, the UDP protocols), the full suite adds what is marked slow. Whole modules
are slow when every test in them runs a closed-loop Drake trial, a subprocess rig, the
notebooks or a sweep; single slow tests elsewhere carry @pytest.mark.slow themselves. Both
tiers run on two pytest-xdist workers (pyproject addopts)."""

import pytest

SLOW_MODULES = {
    "test_closed_loop.py",
    "test_closed_loop_envelope.py",
    "test_closed_loop_vision.py",
    "test_hardware_run.py",
    "test_hardware_sim_rig.py",
    "test_notebooks.py",
    "test_reproduce_sweep.py",
    "test_station_camera_parallel.py",
    "test_station_push.py",
}


def pytest_collection_modifyitems(config, items) -> None:
    for item in items:
        if item.path.name in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
