"""`tipdrake egm-sim`: play the robot controller (and optionally the Net F/T) on this machine.

For dry runs of `tipdrake run` and for trying the EGM link by hand: the emulator streams
EgmRobot to --host:--port every 4 ms like the IRB120 controller, follows the replies with a
joint model, and injects the faults asked for. The joint model is ABB's first-order
joint-mode law (--plant first-order, the default: starts instantly, no physics), or the Drake
simulation station of --scenario (--plant drake: the arm, the tool and the object are
simulated, and the Net F/T emulator streams the simulated sensor's raw reading). With
--plant drake, --tilt-port also streams the object's tilt about its pivot axis (with the
DESIGN.md tag noise) to the PC in the tipdrake-tilt/1 format (tipdrake.hardware.udp_tilt),
standing in for the vision process. It prints a status line every --status-every seconds
until Ctrl-C (or --duration).
"""

import argparse
import contextlib
import time
from pathlib import Path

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
    p.add_argument(
        "--plant",
        choices=("first-order", "drake"),
        default="first-order",
        help="what moves the joints: ABB's first-order law, or the Drake station of --scenario",
    )
    p.add_argument(
        "--scenario",
        default=None,
        help="scenario YAML for --plant drake (default: models/scenarios/box.yaml)",
    )
    p.add_argument(
        "--q0",
        default=None,
        help="initial joints, deg, comma-separated (default: 0,0,0,0,30,0; with --plant drake "
        "the scenario's q0)",
    )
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
    p.add_argument(
        "--tilt-port",
        type=int,
        default=None,
        help="with --plant drake: send the object's tilt to --host at this UDP port",
    )
    p.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        help="with --plant drake: plant seconds per wall second, in (0, 1] (a busy machine's "
        "loopback test: 0.5, and the same time_scale in the hardware scenario)",
    )
    p.add_argument("--duration", type=float, default=None, help="exit after S seconds")
    p.add_argument("--status-every", type=float, default=1.0, help="status line period, s")
    p.set_defaults(handler=_run)


_DEFAULT_Q0_DEG = "0,0,0,0,30,0"
REFERENCE_FILTER_S = 0.02  # the Drake rig's stand-in for the controller's EGM \LpFilter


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
    if args.scenario is not None and args.plant != "drake":
        raise UsageError("--scenario needs --plant drake")
    if not 0.0 < args.time_scale <= 1.0:
        raise UsageError(f"--time-scale must be in (0, 1], got {args.time_scale}")
    if args.time_scale != 1.0 and args.plant != "drake":
        raise UsageError("--time-scale needs --plant drake")
    if args.tilt_port is not None and args.plant != "drake":
        raise UsageError("--tilt-port needs --plant drake (the tilt is the simulated object's)")
    port = _port(args.port, "--port")
    tilt_port = None if args.tilt_port is None else _port(args.tilt_port, "--tilt-port")
    netft_port = None if args.netft_port is None else _port(args.netft_port, "--netft-port")
    q0 = None if args.q0 is None else np.radians(_parse_q0_deg(args.q0))
    with contextlib.ExitStack() as cleanup:  # unwinds: Net F/T, robot, then the rig
        rig = tilt = None
        if args.plant == "drake":
            rig = cleanup.enter_context(_make_rig(args.scenario, q0, args.time_scale))
            q0 = rig.position()
            if tilt_port is not None:
                tilt = _start_tilt_stream(rig, args.host, tilt_port, args.seed + 1)
                cleanup.callback(tilt[0].close)  # after the robot stops: no more steps
        elif q0 is None:
            q0 = np.radians(_parse_q0_deg(_DEFAULT_Q0_DEG))
        config = EgmEmulatorConfig(
            host=args.host, port=port, cycle_s=args.cycle_ms * 1e-3, q0=q0.tolist(), faults=faults
        )
        try:
            emulator = EgmRobotEmulator(config, model=rig)
        except OSError as e:
            raise UsageError(f"cannot open a UDP socket towards {args.host}: {e}") from None
        cleanup.callback(emulator.stop)
        netft = None
        if netft_port is not None:
            netft_config = NetFtEmulatorConfig(
                address=args.host, port=netft_port, rate_hz=args.netft_rate
            )
            try:
                netft = NetFtEmulator(
                    netft_config, wrench_source=None if rig is None else rig.wrench_source
                )
            except OSError as e:
                raise UsageError(f"cannot listen on {args.host}:{netft_port}: {e}") from None
            cleanup.callback(netft.stop)
            netft.start()
        emulator.start()
        print(f"egm-sim: robot -> {args.host}:{port} every {args.cycle_ms:g} ms", flush=True)
        if rig is not None:
            print(
                f"egm-sim: Drake station, object {rig.scenario.object}, "
                f"q0 [deg] = [{', '.join(f'{v:.2f}' for v in np.degrees(q0))}]",
                flush=True,
            )
        if netft is not None:
            host, bound_port = netft.local_address
            print(f"egm-sim: Net F/T RDT server on {host}:{bound_port}", flush=True)
        if tilt is not None:
            print(f"egm-sim: tilt -> {args.host}:{tilt_port} (tipdrake-tilt/1)", flush=True)
        t0 = time.monotonic()
        end = float("inf") if args.duration is None else t0 + args.duration
        while time.monotonic() < end:
            time.sleep(max(0.0, min(args.status_every, end - time.monotonic())))
            print(_status_line(time.monotonic() - t0, emulator, netft, rig, tilt), flush=True)
    return 0


def _start_tilt_stream(rig, host: str, port: int, seed: int):
    """A UdpTiltSender fed by a RigTiltStream on the rig's steps; returns both."""
    from tipdrake.hardware.sim_rig import RigTiltStream
    from tipdrake.hardware.udp_tilt import UdpTiltSender

    sender = UdpTiltSender(host, port)
    return sender, RigTiltStream(rig, sender.send, seed=seed)


def _make_rig(scenario_file: str | None, q0_rad, time_scale: float):
    """The Drake station of the scenario (default: the box), q0 overridden when given."""
    from tipdrake.hardware.sim_rig import SimulatedRig
    from tipdrake.objects import models_dir
    from tipdrake.station import LoadScenario

    path = models_dir() / "scenarios" / "box.yaml" if scenario_file is None else Path(scenario_file)
    if not path.is_file():
        raise UsageError(f"--scenario {path}: no such file")
    scenario = LoadScenario(str(path))
    if q0_rad is not None:
        scenario.q0 = [float(v) for v in q0_rad]
    # Catch up after stalls and smooth the targets as a robot controller does (sim_rig.py).
    return SimulatedRig(
        scenario, realtime=True, reference_filter_s=REFERENCE_FILTER_S, time_scale=time_scale
    )


def _status_line(t: float, emulator, netft, rig, tilt) -> str:
    import numpy as np

    s = emulator.stats
    q = np.degrees(emulator.position())
    line = (
        f"t={t:6.1f} s  sent {s.sent}  lost {s.lost}  dup {s.duplicated}  "
        f"reord {s.reordered}  delayed {s.delayed}  replies {s.replies} (bad {s.bad_replies})  "
        f"q[deg]=[{', '.join(f'{v:.2f}' for v in q)}]"
    )
    if rig is not None:
        timing, reading = rig.timing(), rig.latest()
        line += (
            f"  plant t={reading.sim_time:.2f} s  step {timing.mean_step * 1e3:.2f}/"
            f"{timing.p99_step * 1e3:.2f} ms (mean/p99)  overruns {timing.overruns}  "
            f"|f|={np.linalg.norm(reading.wrench[3:]):.3f} N"
        )
    if netft is not None:
        line += f"  netft {'streaming' if netft.streaming else 'idle'} {netft.records_sent} rec"
    if tilt is not None:
        line += f"  tilt {tilt[1].frames} frames ({tilt[1].dropped} dropped)"
    return line
