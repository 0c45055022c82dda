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


NAMED_LINKS = """\
hardware:
  egm: {address: 10.0.0.2, port: 6511, max_step_rad: 0.002}
  egm_period_s: 0.008
  stop_on_egm_fault: false
  netft: {address: 192.168.1.1, port: 49153}
  ft_period_s: 0.004
"""

DRIVERS = """\
model_drivers:
  irb120: !EgmDriver
    session: {address: 10.0.0.2, port: 6511, max_step_rad: 0.002}
    period_s: 0.008
    stop_on_fault: false
  tool: !NetFtSensorDriver
    sensor: {address: 192.168.1.1, port: 49153}
    period_s: 0.004
"""


def test_model_drivers_spell_the_rig_links_as_the_hardware_section_does():
    from pydrake.common.yaml import yaml_dump_typed

    spelled = LoadScenario(data=DRIVERS)
    assert spelled.hardware == LoadScenario(data=NAMED_LINKS).hardware
    assert spelled.model_drivers == {}
    assert yaml_dump_typed(spelled) == yaml_dump_typed(LoadScenario(data=NAMED_LINKS))


@pytest.mark.parametrize(
    "data, message",
    [
        ("model_drivers:\n  tool: !EgmDriver {}\n", "no !EgmDriver for 'tool'"),
        ("model_drivers:\n  table: !NetFtSensorDriver {}\n", "no !NetFtSensorDriver for 'table'"),
    ],
)
def test_a_driver_on_the_wrong_model_is_one_line_of_bad_input(data, message):
    with pytest.raises(UsageError, match=message) as raised:
        LoadScenario(data=data)
    assert "\n" not in str(raised.value)
