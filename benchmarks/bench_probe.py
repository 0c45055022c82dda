"""`tipdrake probe` in simulation: accuracy and interval coverage of m and the 3-D CoM.

    python benchmarks/bench_probe.py [--objects box,flashlight,heart] [--seeds 3]
        [--faces -y,+y,-x] [--mesh 0.004] [--tilt vision|truth]
    python benchmarks/bench_probe.py --synthetic 200

--synthetic N instead fits N random blocks' probe sets on a real rig
(tipdrake.synthetic.random_real_rig_probe: the tag's latency and noise, lift-off, the arm's
yield, the other real_rig_config effects; widths by ruler, 0.3 mm SD) and prints the
interval coverage and the errors of m and each CoM coordinate.

Each object is planned once (placement, faces, tool tilt) and probed with every seed: the
full closed loop on each face (MPC, eta 0.1; the tilt from camera0 along each push's pivot
axis, or with --tilt truth the pose with the tag noise model), then the joint fit. An
object whose plan is refused is reported with the reason. Prints per probe the mass
error, the CoM error per axis and whether the 95 % intervals cover the truth, each
probe's summed push cycles and wall time and each push's tilt error, then the medians and
the coverage over all probes.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tipdrake.commands.simulate import object_scenario
from tipdrake.probe_plan import parse_faces, plan_probe
from tipdrake.probe_run import run_probe


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="box,flashlight,heart")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--faces", default="-y,+y,-x")
    parser.add_argument("--mesh", type=float, default=None, help="fingertip mesh (m)")
    parser.add_argument("--tilt", choices=("vision", "truth"), default="vision")
    parser.add_argument("--synthetic", type=int, default=0, metavar="N")
    args = parser.parse_args()
    if args.synthetic:
        synthetic(args.synthetic)
        return
    faces = parse_faces(args.faces)
    rows = []
    for name in args.objects.split(","):
        base = object_scenario(name, "--object")
        base.fingertip_mesh_resolution = args.mesh
        plan = plan_probe(base, faces)
        print("\n".join(plan.lines()), flush=True)
        if plan.refusal():
            print(f"{name}: not probed ({plan.refusal()})", flush=True)
            continue
        for seed in range(args.seeds):
            start = time.perf_counter()
            run = run_probe(plan, seed=seed, tilt=args.tilt)
            wall = time.perf_counter() - start
            est, truth = run.estimate, run.probe.truth if run.probe else None
            if est is None or not est.ok:
                reason = est.reason if est is not None else "toppled"
                print(f"{name} seed {seed}: refused ({reason})", flush=True)
                rows.append(None)
                continue
            m_err = est.mass / truth["mass"] - 1
            m_cov = est.mass_ci95[0] <= truth["mass"] <= est.mass_ci95[1]
            com_err = [
                None if c is None else c - t for c, t in zip(est.com, truth["com"], strict=True)
            ]
            com_cov = [
                None if ci is None else ci[0] <= t <= ci[1]
                for ci, t in zip(est.com_ci95, truth["com"], strict=True)
            ]
            rows.append((m_err, m_cov, com_err, com_cov))
            shown = "  ".join(
                f"{axis} -" if e is None else f"{axis} {1e3 * e:+.2f} mm{'' if c else '!'}"
                for axis, e, c in zip("xyz", com_err, com_cov, strict=True)
            )
            cycles = sum(p.cycle_s for p in run.pushes)
            tilts = ", ".join(f"{p.face} {p.tilt} {np.degrees(p.tilt_rms):.2f}" for p in run.pushes)
            print(
                f"{name} seed {seed}: m {100 * m_err:+.2f} %{'' if m_cov else '!'}  {shown}  "
                f"(pushes' cycles {cycles:.0f} s, wall {wall:.0f} s; tilt error, deg rms: "
                f"{tilts}; ! = outside the 95 % interval)",
                flush=True,
            )
    done = [r for r in rows if r is not None]
    print(f"\n{len(done)} of {len(rows)} probes estimated")
    if not done:
        return
    m = np.abs([r[0] for r in done])
    print(f"median |m error| {100 * np.median(m):.2f} %, max {100 * m.max():.2f} %")
    print(f"m covered {sum(r[1] for r in done)}/{len(done)}")
    for k, axis in enumerate("xyz"):
        errs = [abs(r[2][k]) for r in done if r[2][k] is not None]
        covs = [r[3][k] for r in done if r[3][k] is not None]
        if errs:
            print(
                f"com {axis}: median |error| {1e3 * np.median(errs):.2f} mm, max "
                f"{1e3 * max(errs):.2f} mm, covered {sum(covs)}/{len(covs)}"
            )


def synthetic(n: int) -> None:
    from tipdrake.estimation.probe_fit import estimate_probe
    from tipdrake.synthetic import random_real_rig_probe

    rng = np.random.default_rng(0)
    rows, refused = [], 0
    for k in range(n):
        probe = random_real_rig_probe(rng, seed=100 * k)
        e = estimate_probe(probe)
        if not e.ok:
            refused += 1
            continue
        t = probe.truth
        errors = [e.mass / t["mass"] - 1] + [c - tc for c, tc in zip(e.com, t["com"], strict=True)]
        inside = [e.mass_ci95[0] <= t["mass"] <= e.mass_ci95[1]] + [
            ci[0] <= tc <= ci[1] for ci, tc in zip(e.com_ci95, t["com"], strict=True)
        ]
        rows.append((errors, inside))
        if (k + 1) % 20 == 0:
            print(f"{k + 1}/{n} probe sets", flush=True)
    print(f"\n{len(rows)} of {n} real-rig probe sets estimated, {refused} refused")
    err = np.abs(np.array([r[0] for r in rows]))
    cov = np.array([r[1] for r in rows]).mean(axis=0)
    for i, (name, unit, scale) in enumerate(
        [("m", "%", 100.0), ("x_c", "mm", 1e3), ("y_c", "mm", 1e3), ("z_c", "mm", 1e3)]
    ):
        print(
            f"{name}: median |error| {scale * np.median(err[:, i]):.2f} {unit}, p95 "
            f"{scale * np.percentile(err[:, i], 95):.2f} {unit}, 95 % interval covers "
            f"{100 * cov[i]:.0f} %"
        )


if __name__ == "__main__":
    main()
