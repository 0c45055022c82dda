"""Net F/T: record encoding, counts per unit, the driver against a fake sensor and the
emulator, and the NetFtSensor Drake system's tare, all on loopback."""

import re
import socket
import struct
import threading
import time

import numpy as np
import pytest

from tipdrake.hardware.netft_driver import NetFtConfig, NetFtDriver, NetFtTimeoutError
from tipdrake.hardware.netft_emulator import NetFtEmulator, NetFtEmulatorConfig
from tipdrake.hardware.netft_protocol import (
    NetFtCalibration,
    RdtCommand,
    RdtFormatError,
    RdtRecord,
    decode_records,
    decode_request,
    encode_record,
    encode_request,
)

# a sensor configured in N and N mm, with non-default counts per unit
CAL = NetFtCalibration(
    counts_per_force=1000.0, counts_per_torque=500.0, torque_unit_in_newton_metre=1e-3
)


def test_request_bytes_are_big_endian():
    assert encode_request(RdtCommand.START_REALTIME) == bytes.fromhex("1234000200000000")
    assert encode_request(RdtCommand.SET_SOFTWARE_BIAS, 7) == bytes.fromhex("1234004200000007")
    assert decode_request(bytes.fromhex("1234000000000000")) == (RdtCommand.STOP, 0)
    with pytest.raises(RdtFormatError):
        decode_request(bytes.fromhex("4321000200000000"))


def test_record_layout_and_counts_per_unit():
    data = struct.pack(">III6i", 9, 11, 0, 1500, -2000, 3000, 250, -500, 1000)
    assert len(data) == 36
    (record,) = decode_records(data)
    assert record == RdtRecord(9, 11, 0, (1500, -2000, 3000, 250, -500, 1000))
    assert encode_record(record) == data
    wrench = CAL.wrench_from_counts(np.array(record.counts))
    # torque first: 250 counts / 500 per N mm = 0.5 N mm = 5e-4 N m; force 1500/1000 = 1.5 N
    np.testing.assert_allclose(wrench, [5e-4, -1e-3, 2e-3, 1.5, -2.0, 3.0])
    np.testing.assert_array_equal(CAL.counts_from_wrench(wrench), record.counts)


def test_buffered_datagram_and_bad_sizes():
    two = encode_record(RdtRecord(1, 1, 0, (0,) * 6)) + encode_record(RdtRecord(2, 2, 0, (1,) * 6))
    assert [r.rdt_sequence for r in decode_records(two)] == [1, 2]
    for bad in (b"", b"\x00" * 35, b"\x00" * 37):
        with pytest.raises(RdtFormatError):
            decode_records(bad)


def test_calibration_rejects_non_positive_counts():
    with pytest.raises(ValueError, match="counts_per_force"):
        NetFtDriver(NetFtConfig(calibration=NetFtCalibration(counts_per_force=0.0)))


class FakeSensor:
    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.client = None

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def expect(self, command: RdtCommand) -> None:
        """Receive `command`; extra start retries (a slow test machine) are skipped."""
        while True:
            data, self.client = self.sock.recvfrom(64)
            got = decode_request(data)[0]
            if got == command:
                return
            assert got == RdtCommand.START_REALTIME, got

    def send(self, rdt: int, counts=(1000, 0, 0, 0, 0, 0), status: int = 0) -> None:
        self.sock.sendto(encode_record(RdtRecord(rdt, rdt, status, counts)), self.client)


@pytest.fixture
def fake():
    sensor = FakeSensor()
    yield sensor
    sensor.sock.close()


def wait_for(predicate, timeout_s=1.0):
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.002)
    return predicate()


def start_in_thread(driver):
    """driver.start() in a thread: result["first"] is its reading, result["error"] what it
    raised."""
    result = {}

    def start():
        try:
            result["first"] = driver.start()
        except NetFtTimeoutError as e:
            result["error"] = e

    thread = threading.Thread(target=start)
    thread.start()
    return thread, result


def test_driver_retries_start_then_tracks_gaps_reordering_status_and_stale(fake):
    driver = NetFtDriver(
        NetFtConfig(port=fake.port, calibration=CAL, start_retry_s=0.05, stale_after_s=0.05)
    )
    try:
        thread, result = start_in_thread(driver)
        fake.expect(RdtCommand.START_REALTIME)  # "lost": not answered
        fake.expect(RdtCommand.START_REALTIME)  # the retry
        for rdt, fx in ((1, 1000), (2, 2000), (2, 2000), (5, 5000), (4, 4000)):
            fake.send(rdt, (fx, 0, 0, 0, 0, 0))
        thread.join(2.0)
        assert result["first"] is not None
        assert wait_for(lambda: driver.sequence_counts().received == 5)
        counts = driver.sequence_counts()
        assert (counts.lost, counts.duplicates, counts.late) == (2, 1, 1)
        assert driver.latest().rdt_sequence == 5  # the late record 4 is dropped
        assert driver.latest().wrench[3] == pytest.approx(5.0)
        assert not driver.is_stale()
        fake.send(6, status=0x8000_0000)
        assert wait_for(lambda: driver.last_status != 0)
        assert driver.is_stale()  # a non-zero status: the data is not to be trusted
        assert driver.latest().rdt_sequence == 5  # the last healthy reading is kept
        assert driver.counters.unhealthy == 1
        fake.send(7)
        assert wait_for(lambda: not driver.is_stale())
        assert wait_for(driver.is_stale, timeout_s=0.5)  # silence -> stale
        driver.bias()
        fake.expect(RdtCommand.SET_SOFTWARE_BIAS)
        fake.sock.sendto(b"\x00" * 10, fake.client)
        assert wait_for(lambda: driver.counters.malformed == 1)
    finally:
        driver.stop()
    fake.expect(RdtCommand.STOP)


def test_driver_start_times_out_with_the_address(fake):
    driver = NetFtDriver(NetFtConfig(port=fake.port, start_attempts=2, start_retry_s=0.02))
    try:
        with pytest.raises(NetFtTimeoutError, match=f"127.0.0.1:{fake.port}"):
            driver.start()
    finally:
        driver.stop()


def test_a_stream_of_unhealthy_records_is_reported_as_such_not_as_silence(fake):
    driver = NetFtDriver(NetFtConfig(port=fake.port, start_attempts=3, start_retry_s=0.05))
    try:
        thread, result = start_in_thread(driver)
        for rdt in (1, 2, 3):
            fake.expect(RdtCommand.START_REALTIME)
            fake.send(rdt, status=0x8000_0001)  # answers every request, flags every record
        thread.join(2.0)
    finally:
        driver.stop()
    assert "first" not in result
    message = str(result["error"])
    assert f"127.0.0.1:{fake.port}" in message and "sent no record" not in message
    assert re.search(r"non-zero status \(status 0x80000001, [123] records\)", message), message


def test_an_unresolvable_address_names_the_host():
    with pytest.raises(OSError, match="Net F/T address 'no-such-host.invalid': cannot resolve"):
        NetFtDriver(NetFtConfig(address="no-such-host.invalid"))


def test_netft_sensor_system_tares_then_freezes_and_reports_stale():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from tipdrake.hardware.netft_sensor import NetFtSensor

    load = {"wrench": np.array([0.01, 0.0, -0.02, 1.0, -2.0, 6.0])}  # tool weight etc.
    emulator = NetFtEmulator(
        NetFtEmulatorConfig(port=0, calibration=CAL, rate_hz=500.0),
        wrench_source=lambda t: load["wrench"],
    )
    emulator.start()
    driver = NetFtDriver(NetFtConfig(port=emulator.local_address[1], calibration=CAL))
    try:
        builder = DiagramBuilder()
        sensor = builder.AddSystem(NetFtSensor(driver, period_s=0.002))
        tare = builder.AddSystem(ConstantVectorSource(np.array([1.0])))
        builder.Connect(tare.get_output_port(), sensor.GetInputPort("ft_sensor.tare"))
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.set_target_realtime_rate(1.0)
        simulator.AdvanceTo(0.1)
        context = sensor.GetMyContextFromRoot(simulator.get_context())
        wrench = sensor.GetOutputPort("ft_sensor.wrench")
        stale = sensor.GetOutputPort("ft_sensor.stale")
        np.testing.assert_allclose(wrench.Eval(context), 0.0, atol=2e-3)  # taring: ~zero
        assert stale.Eval(context)[0] == 0.0
        tare.get_mutable_source_value(
            tare.GetMyMutableContextFromRoot(simulator.get_mutable_context())
        ).SetFromVector([0.0])  # release: offset frozen
        load["wrench"] = load["wrench"] + np.array([0, 0, 0, 2.5, 0, 0])  # contact
        simulator.AdvanceTo(0.2)
        np.testing.assert_allclose(wrench.Eval(context), [0, 0, 0, 2.5, 0, 0], atol=2e-3)
        emulator.stop()  # the sensor goes silent
        simulator.AdvanceTo(0.35)
        assert stale.Eval(context)[0] == 1.0
    finally:
        driver.stop()
        emulator.stop()
