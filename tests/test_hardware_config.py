"""One scenario schema for simulation and the rig: the rig is the scenario's `hardware:`
section, and a file in the retired `setup:` layout is refused with how to move it."""

import pytest

from tipdrake.cli import main
from tipdrake.errors import UsageError
from tipdrake.hardware.config import HardwareConfig
from tipdrake.hardware.run import LoadHardwareScenario
from tipdrake.hardware.udp_tilt import UdpTiltConfig
from tipdrake.objects import models_dir
from tipdrake.station import LoadScenario

SCENARIOS = models_dir() / "scenarios"

RETIRED = """\
setup:
  object: box
hardware:
  egm: {port: 6510}
eta: 0.2
"""


def test_the_shipped_rig_scenario_is_the_box_scene_with_a_hardware_section():
    rig = LoadHardwareScenario(str(SCENARIOS / "hardware.yaml"))
    sim = LoadScenario(str(SCENARIOS / "box.yaml"))
    assert (rig.object, rig.object_pose, rig.q0) == (sim.object, sim.object_pose, sim.q0)
    assert isinstance(rig.hardware, HardwareConfig)
    assert isinstance(rig.hardware.tilt, UdpTiltConfig) and rig.hardware.tilt.port == 6600
    assert (rig.hardware.egm.port, rig.hardware.netft.port) == (6510, 49152)
    # A simulation scenario carries the rig's defaults, unused until it runs on hardware.
    assert sim.hardware == HardwareConfig()


def test_the_retired_layout_gets_a_one_line_migration_note(tmp_path, capsys):
    with pytest.raises(UsageError, match="setup: section is retired"):
        LoadHardwareScenario(data=RETIRED)
    old = tmp_path / "old.yaml"
    old.write_text(RETIRED)
    assert main(["run", "--scenario", str(old), "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(old) in err and "under hardware:" in err


def test_a_misplaced_rig_field_is_bad_input_naming_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("object: box\neta: 0.2\n")  # eta belongs under hardware:
    with pytest.raises(UsageError, match="bad.yaml: bad scenario"):
        LoadHardwareScenario(str(bad))
