"""`tipdrake egm-sim`: play the robot controller (and optionally the Net F/T) on this machine.

For dry runs of `tipdrake run` and for trying the EGM link by hand: the emulator streams
EgmRobot to --host:--port every 4 ms like the IRB120 controller, follows the replies with a
first-order joint model, and injects the faults asked for. It prints a status line every
--status-every seconds until Ctrl-C (or --duration).
"""

import argparse
import time

from tipdrake.errors import UsageError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "egm-sim",
        help="robot-side EGM emulator (and Net F/T emulator) for dry runs",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("--host", default="127.0.0.1", help="address of the PC running tipdrake")
    p.add_argument("--port", type=int, default=6510, help="the PC's EGM port")
    p.add_argument("--cycle-ms", type=float, default=4.0, help="robot cycle (default 4 ms)")
    p.add_argument("--q0", default="0,0,0,0,30,0", help="initial joints, deg, comma-separated")
    p.add_argument("--loss", type=float, default=0.0, help="probability a message is dropped")
    p.add_argument("--duplicate", type=float, default=0.0, help="probability of a duplicate")
    p.add_argument("--reorder", type=float, default=0.0, help="probability of a swap")
    p.add_argument("--delay-spike", type=float, default=0.0, help="probability a spike starts")
    p.add_argument("--delay-spike-ms", type=float, default=50.0, help="length of a spike")
    p.add_argument("--stop-after", type=float, default=None, help="go silent after S seconds")
    p.add_argument("--motors-off-after", type=float, default=None, help="motors off after S s")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--netft-port", type=int, default=None, help="also emulate a Net F/T here")
    p.add_argument("--netft-rate", type=float, default=500.0, help="Net F/T rate, Hz")
    p.add_argument("--duration", type=float, default=None, help="exit after S seconds")
    p.add_argument("--status-every", type=float, default=1.0, help="status line period, s")
    p.set_defaults(handler=_run)


def _probability(args: argparse.Namespace, name: str) -> float:
    value = getattr(args, name)
    if not 0.0 <= value <= 1.0:
        raise UsageError(f"--{name.replace('_', '-')} must be a probability in [0, 1], got {value}")
    return value


def _port(value: int, flag: str) -> int:
    if not 0 <= value <= 65535:
        raise UsageError(f"{flag} must be a UDP port in 0..65535, got {value}")
    return value


def _parse_q0_deg(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"--q0 must be 6 comma-separated numbers (deg), got {text!r}") from None
    if len(values) != 6:
        raise UsageError(f"--q0 needs 6 joint values (deg), got {len(values)}")
    return values


def _run(args: argparse.Namespace) -> int:
    import numpy as np

    from tipdrake.hardware.egm_emulator import (
        EgmEmulatorConfig,
        EgmFaultInjection,
        EgmRobotEmulator,
    )
    from tipdrake.hardware.netft_emulator import NetFtEmulator, NetFtEmulatorConfig

    faults = EgmFaultInjection(
        loss=_probability(args, "loss"),
        duplicate=_probability(args, "duplicate"),
        reorder=_probability(args, "reorder"),
        delay_spike_probability=_probability(args, "delay_spike"),
        delay_spike_s=args.delay_spike_ms * 1e-3,
        stop_sending_after_s=args.stop_after,
        motors_off_after_s=args.motors_off_after,
        seed=args.seed,
    )
    if args.cycle_ms <= 0 or args.status_every <= 0 or args.netft_rate <= 0:
        raise UsageError("--cycle-ms, --status-every and --netft-rate must be > 0")
    config = EgmEmulatorConfig(
        host=args.host,
        port=_port(args.port, "--port"),
        cycle_s=args.cycle_ms * 1e-3,
        q0=np.radians(_parse_q0_deg(args.q0)).tolist(),
        faults=faults,
    )
    try:
        emulator = EgmRobotEmulator(config)
    except OSError as e:
        raise UsageError(f"cannot open a UDP socket towards {args.host}: {e}") from None
    netft = None
    if args.netft_port is not None:
        netft_config = NetFtEmulatorConfig(
            address=args.host, port=_port(args.netft_port, "--netft-port"), rate_hz=args.netft_rate
        )
        try:
            netft = NetFtEmulator(netft_config)
        except OSError as e:
            emulator.stop()
            raise UsageError(f"cannot listen on {args.host}:{args.netft_port}: {e}") from None
        netft.start()
    emulator.start()
    print(f"egm-sim: robot -> {args.host}:{args.port} every {args.cycle_ms:g} ms", flush=True)
    if netft is not None:
        host, port = netft.local_address
        print(f"egm-sim: Net F/T RDT server on {host}:{port}", flush=True)
    t0 = time.monotonic()
    end = float("inf") if args.duration is None else t0 + args.duration
    try:
        while time.monotonic() < end:
            time.sleep(max(0.0, min(args.status_every, end - time.monotonic())))
            print(_status_line(time.monotonic() - t0, emulator, netft), flush=True)
    finally:
        emulator.stop()
        if netft is not None:
            netft.stop()
    return 0


def _status_line(t: float, emulator, netft) -> str:
    import numpy as np

    s = emulator.stats
    q = np.degrees(emulator.position())
    line = (
        f"t={t:6.1f} s  sent {s.sent}  lost {s.lost}  dup {s.duplicated}  "
        f"reord {s.reordered}  delayed {s.delayed}  replies {s.replies} (bad {s.bad_replies})  "
        f"q[deg]=[{', '.join(f'{v:.2f}' for v in q)}]"
    )
    if netft is not None:
        line += f"  netft {'streaming' if netft.streaming else 'idle'} {netft.records_sent} rec"
    return line
