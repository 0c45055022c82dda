"""`tipdrake run --probe`'s sequence end to end on loopback, against `egm-sim --plant drake`.

    python benchmarks/bench_hardware_probe.py [--object box] [--time-scale 0.25] [--out DIR]

The operator's part is played by this script: before each face's push (the confirmation
prompt) it starts a Drake-plant rig (`egm-sim --plant drake`: the arm, the F/T sensor, the
object and the tilt stream) with the object at the plan's placement and the arm at that
face's start, as the robot program's MoveAbsJ would leave them, and stops it after the
push. Each push is the real `tipdrake run` trial over UDP (EGM, Net F/T, tilt stream);
the joint fit is printed against the model's truth, with the pushes' cycles and the wall
time. A rig per face stands in for one object that the pushes leave where it stood.
"""

from __future__ import annotations

import argparse
import math
import queue
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed

from tipdrake.hardware.probe import face_instructions, plan_hardware_probe, run_hardware_probe
from tipdrake.hardware.run import LoadHardwareScenario
from tipdrake.hardware.socket_loop import free_udp_ports
from tipdrake.objects import models_dir
from tipdrake.probe_plan import truth_com
from tipdrake.station import Scenario
from tipdrake.trial import write_trial

REPO = Path(__file__).resolve().parents[1]


def _start_rig(scenario: Scenario, ports: list[int], time_scale: float, folder: Path):
    path = folder / "rig.yaml"
    path.write_text(yaml_dump_typed(scenario, schema=Scenario))
    egm, netft, tilt = ports
    command = [sys.executable, "-m", "tipdrake.cli", "egm-sim", "--plant", "drake"]
    command += ["--scenario", str(path), "--port", str(egm), "--netft-port", str(netft)]
    command += ["--tilt-port", str(tilt), "--time-scale", str(time_scale), "--duration", "600"]
    rig = subprocess.Popen(
        command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in rig.stdout], daemon=True).start()
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:
        try:
            if "egm-sim: tilt ->" in lines.get(timeout=0.5):
                return rig
        except queue.Empty:
            if rig.poll() is not None:
                raise RuntimeError("egm-sim exited before it streamed") from None
    rig.terminate()
    raise RuntimeError("egm-sim did not start streaming in 120 s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="box")
    parser.add_argument("--time-scale", type=float, default=0.25)
    parser.add_argument("--out", metavar="DIR", help="write each push's trial here")
    args = parser.parse_args()
    scenario = LoadHardwareScenario(str(models_dir() / "scenarios" / "hardware.yaml"))
    scenario.object = args.object
    ports = free_udp_ports(3)
    hw = scenario.hardware
    hw.egm.port, hw.netft.port, hw.tilt.port = ports
    # The rig and this loop share two cores: the link gets the slack of the loopback tests.
    hw.egm.comm_timeout_s, hw.ft_stale_s, hw.time_scale = 1.0, 1.0, args.time_scale
    plan = plan_hardware_probe(scenario, ("-y", "+y", "-x"), math.radians(30.0))
    print("\n".join(plan.lines()), flush=True)
    faces = {f.face: f for f in plan.pushable}
    rig: list[subprocess.Popen] = []

    def confirm(face: str) -> bool:
        for proc in rig:
            proc.terminate()
            proc.wait(10.0)
        rig.clear()
        print(face_instructions(plan, faces[face]), flush=True)
        rig.append(_start_rig(faces[face].scenario, ports, args.time_scale, folder))
        return True

    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        try:
            result = run_hardware_probe(plan, confirm)
            if args.out:
                out = Path(args.out)
                out.mkdir(parents=True, exist_ok=True)
                for k, (_, pushed) in enumerate(result.pushes):
                    if pushed.trial is not None:
                        write_trial(pushed.trial, out / f"trial_{k}")
        finally:
            for proc in rig:
                proc.terminate()
                proc.wait(10.0)
    wall = time.perf_counter() - start
    for face, pushed in result.pushes:
        state = pushed.status + (f" ({pushed.reason})" if pushed.reason else "")
        print(f"push {face}: {state}, cycle {pushed.cycle_s:.1f} s", flush=True)
    if result.estimate is None or not result.estimate.ok:
        print(f"probe refused: {result.reason}")
        return
    est, first = result.estimate, plan.pushable[0].setup
    com = truth_com(first)
    m_err = est.mass / first.mass - 1
    errors = ", ".join(
        "-" if c is None else f"{1e3 * (c - t):+.2f}" for c, t in zip(est.com, com, strict=True)
    )
    cycles = sum(p.cycle_s for _, p in result.pushes)
    print(
        f"{args.object} on the hardware path: m {100 * m_err:+.2f} % (95 % interval "
        f"{est.mass_ci95[0]:.4f}-{est.mass_ci95[1]:.4f} kg, truth {first.mass:.4f}), CoM error "
        f"({errors}) mm; pushes' cycles {cycles:.0f} s, wall {wall:.0f} s at time scale "
        f"{args.time_scale:g}"
    )
    inside = [bool(est.mass_ci95[0] <= first.mass <= est.mass_ci95[1])] + [
        ci is None or bool(ci[0] <= t <= ci[1]) for ci, t in zip(est.com_ci95, com, strict=True)
    ]
    print(f"the 95 % intervals cover the truth on {sum(inside)} of 4 (m, x, y, z): {inside}")


if __name__ == "__main__":
    main()
