"""The paper's sweep (objects x eta x seeds x controller), run in parallel processes.

Each run is exactly what `tipdrake simulate --object OBJ --eta ETA --controller C --seed S`
does: the object's scenario YAML, `run_trial(TrialConfig(...))`, and the offline refit of the
recorded log as the reported estimate. Runs go to a ProcessPoolExecutor with the *spawn*
context: every worker imports Drake afresh and builds its own diagram (Drake systems are not
shared across processes, and fork after Drake's threads start is unsafe). A worker that
raises does not stop the sweep: its row says status "error" with the exception's message.

Workers report their simulated time and phase through a manager queue, so the progress bar
on stderr shows what is running, not just how many have finished. With engine "ray" the
runs are Ray tasks (tipdrake.ray_tasks) instead: each writes its trial files to its own
temporary directory and returns them with its row, so a cluster's nodes need no shared
disk; the bar then counts finished runs.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import queue
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from tipdrake import paper
from tipdrake.reproduce.results import Row, empty_row, row_from_result

CONTROLLERS = ("mpc", "constant")
FULL_SEEDS = 3


@dataclass(frozen=True)
class RunSpec:
    """One simulated trial of the sweep."""

    object: str
    eta: float
    controller: str = "mpc"
    seed: int = 0
    noiseless: bool = False  # ideal sensors (tipdrake.experiments.ideal_sensors)

    @property
    def name(self) -> str:
        """File stem of its trial log, without dots (a dot would read as a suffix):
        box_eta0p1_mpc_s0 (box_eta0p1_mpc_s0_ideal without sensor noise)."""
        eta = f"{self.eta:g}".replace(".", "p")
        ideal = "_ideal" if self.noiseless else ""
        return f"{self.object}_eta{eta}_{self.controller}_s{self.seed}{ideal}"


def plan(
    quick: bool,
    objects: Sequence[str] = paper.OBJECTS,
    etas: Sequence[float] = paper.ETAS,
    seeds: int | None = None,
    noiseless: bool = False,
) -> list[RunSpec]:
    """The runs of a sweep, longest expected first (so the pool's tail is short).

    quick: one seed, MPC for every object x eta, plus the constant-speed (paper) controller
    on the box at the paper's Table I eta (0.1) for the MPC vs constant comparison (or at the
    first eta given, when 0.1 is not among them). Full: `seeds` seeds (default FULL_SEEDS)
    and both controllers everywhere. noiseless: every run with ideal sensors.
    """
    n_seeds = seeds if seeds is not None else (1 if quick else FULL_SEEDS)
    etas = [float(e) for e in etas]
    pair_eta = paper.BOX_ETA if paper.BOX_ETA in etas else (etas[0] if etas else None)

    def wanted(obj: str, eta: float, controller: str) -> bool:
        return controller == "mpc" or not quick or (obj == "box" and eta == pair_eta)

    runs = [
        RunSpec(o, e, c, s, noiseless)
        for o in objects
        for e in etas
        for s in range(n_seeds)
        for c in CONTROLLERS
        if wanted(o, e, c)
    ]
    return sorted(runs, key=_expected_cost, reverse=True)


def _expected_cost(spec: RunSpec) -> float:
    """A rough wall-time rank: constant speed is ~3x slower, heavy and deep pushes longer."""
    mass = {"monitor": 3.0, "box": 1.5}.get(spec.object, 1.0)
    return (3.0 if spec.controller == "constant" else 1.0) * mass * (1.5 - spec.eta)


def scenario_path(obj: str) -> Path:
    """models/scenarios/OBJ.yaml, the scenario `tipdrake simulate --object OBJ` loads."""
    from tipdrake.objects import models_dir

    return models_dir() / "scenarios" / f"{obj}.yaml"


def run_one(spec: RunSpec, trials_dir: str | None = None, progress_queue=None) -> Row:
    """Simulate one run and return its results.csv row (worker entry point; picklable).

    With trials_dir, the trial log (NAME.csv + NAME.json) and its fit plot (NAME_fit.png)
    are written there, so every number in the row can be re-derived with
    `tipdrake estimate`.
    """
    row = empty_row(spec.object, spec.eta, spec.controller, spec.seed)
    try:
        from tipdrake.closed_loop import TrialConfig
        from tipdrake.experiments import ideal_sensors, run_trial
        from tipdrake.station import LoadScenario

        scenario = LoadScenario(str(scenario_path(spec.object)))
        config = TrialConfig(
            scenario=scenario, eta=spec.eta, controller=spec.controller, seed=spec.seed
        )
        if spec.noiseless:
            config = ideal_sensors(config)

        def report(t: float, phase: str) -> None:
            if progress_queue is not None:
                progress_queue.put((spec.name, t, phase))

        result, _, _ = run_trial(config, progress=report)
        row_from_result(row, result)
        if trials_dir is not None:
            _save_trial(result, Path(trials_dir), spec, row)
    except Exception as e:  # noqa: BLE001 - one failed run must not end the sweep
        row.update(status="error", reason=f"{type(e).__name__}: {str(e).splitlines()[0]}")
    return row


def _save_trial(result, trials_dir: Path, spec: RunSpec, row: Row) -> None:
    from tipdrake.plots import plot_fit
    from tipdrake.trial import write_trial

    trials_dir.mkdir(parents=True, exist_ok=True)
    write_trial(result.trial, trials_dir / spec.name)
    title = f"{spec.object}, eta {spec.eta:g}, {spec.controller}, seed {spec.seed}"
    plot_fit(result.offline, trials_dir / f"{spec.name}_fit.png", title=title)
    row["trial"] = f"{trials_dir.name}/{spec.name}"


class ProgressBar:
    """One line on stderr, redrawn in place on a terminal; elsewhere (CI logs, notebooks)
    one plain line per finished run, so logs stay readable."""

    def __init__(self, total: int, stream=None, width: int = 24):
        self.total, self.width = total, width
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done, self.failed = 0, 0
        self.running: dict[str, tuple[float, str]] = {}
        self.start = time.perf_counter()

    def _elapsed(self) -> str:
        s = int(time.perf_counter() - self.start)
        return f"{s // 60}m{s % 60:02d}s"

    def update(self, name: str, t: float, phase: str) -> None:
        self.running[name] = (t, phase)
        if self.tty:
            self._draw()

    def finish_run(self, row: Row, name: str | None = None) -> None:
        """One run ended; `name` is its RunSpec's (rebuilt from the row when not given)."""
        if name is None:
            name = RunSpec(row["object"], row["eta"], row["controller"], row["seed"]).name
        self.running.pop(name, None)
        self.done += 1
        self.failed += row["status"] != "ok"
        if self.tty:
            self._draw()
        else:
            note = "" if row["status"] == "ok" else f" ({row['reason']})"
            print(
                f"[{self.done}/{self.total}] {name}: {row['status']}{note} "
                f"{self._elapsed()} elapsed",
                file=self.stream,
                flush=True,
            )

    def tick(self) -> None:
        if self.tty:
            self._draw()

    def _draw(self) -> None:
        filled = int(self.width * self.done / max(1, self.total))
        bar = "#" * filled + "." * (self.width - filled)
        now = ", ".join(f"{n} {p} {t:.0f}s" for n, (t, p) in sorted(self.running.items()))
        line = f"\r[{bar}] {self.done}/{self.total} ({self.failed} not ok) {self._elapsed()}"
        if now:
            line += f" | {now}"
        columns = shutil.get_terminal_size((160, 24)).columns - 1
        self.stream.write(line[: columns + 1].ljust(columns + 1))
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _ray_run_one(item: tuple[int, RunSpec, bool]) -> tuple[int, Row, dict[str, bytes]]:
    """run_one on a Ray node: (index, row, the trial's files by name)."""
    index, spec, keep_trial = item
    with tempfile.TemporaryDirectory() as tmp:
        row = run_one(spec, tmp if keep_trial else None)
        files = {p.name: p.read_bytes() for p in Path(tmp).iterdir()}
    return index, row, files


def _run_sweep_ray(specs, jobs, trials_dir, address, on_row) -> None:
    from tipdrake.ray_tasks import ray_map

    def received(result: tuple[int, Row, dict[str, bytes]]) -> None:
        index, row, files = result
        if files:
            trials = Path(trials_dir)
            trials.mkdir(parents=True, exist_ok=True)
            for name, data in files.items():
                (trials / name).write_bytes(data)
            row["trial"] = f"{trials.name}/{specs[index].name}"
        on_row(index, row)

    items = [(i, s, trials_dir is not None) for i, s in enumerate(specs)]
    ray_map(_ray_run_one, items, address, jobs, received)


def run_sweep(
    specs: Iterable[RunSpec],
    jobs: int | None = None,
    trials_dir: str | os.PathLike | None = None,
    on_done: Callable[[list[Row]], None] | None = None,
    stream=None,
    engine: str = "local",
    address: str | None = None,
) -> list[Row]:
    """Run every spec on `jobs` processes (default: all cores), or as Ray tasks with engine
    "ray" (on the cluster at `address`, or a local instance of `jobs` CPUs); rows in the
    specs' order.

    on_done gets the rows finished so far each time a run finishes (the CLI rewrites
    results.csv with them, so an interrupted sweep keeps what it finished).
    """
    specs = list(specs)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(specs) or 1))
    bar = ProgressBar(len(specs), stream=stream)
    trials = str(trials_dir) if trials_dir is not None else None
    rows: dict[int, Row] = {}
    if engine == "ray":

        def on_row(index: int, row: Row) -> None:
            rows[index] = row
            bar.finish_run(row, specs[index].name)
            if on_done is not None:
                on_done([rows[i] for i in sorted(rows)])

        try:
            _run_sweep_ray(specs, jobs, trials, address, on_row)
        finally:
            bar.close()
        return [rows[i] for i in sorted(rows)]
    context = multiprocessing.get_context("spawn")
    with context.Manager() as manager:
        progress = manager.Queue()
        with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
            futures = {pool.submit(run_one, s, trials, progress): i for i, s in enumerate(specs)}
            pending = set(futures)
            try:
                while pending:
                    finished, pending = cf.wait(
                        pending, timeout=0.5, return_when=cf.FIRST_COMPLETED
                    )
                    _drain(progress, bar)
                    for future in finished:
                        spec = specs[futures[future]]
                        row = _row_of(future, spec)
                        rows[futures[future]] = row
                        bar.finish_run(row, spec.name)
                        if on_done is not None:
                            on_done([rows[i] for i in sorted(rows)])
                    bar.tick()
            except KeyboardInterrupt:
                for future in pending:
                    future.cancel()
                raise
            finally:
                bar.close()
    return [rows[i] for i in sorted(rows)]


def _row_of(future: cf.Future, spec: RunSpec) -> Row:
    """The worker's row; a worker process that died (not a Python exception) becomes an
    'error' row instead of aborting the sweep."""
    try:
        return future.result()
    except Exception as e:  # noqa: BLE001 - e.g. BrokenProcessPool after a native crash
        row = empty_row(spec.object, spec.eta, spec.controller, spec.seed)
        row.update(status="error", reason=f"{type(e).__name__}: {e}")
        return row


def _drain(progress_queue, bar: ProgressBar) -> None:
    while True:
        try:
            name, t, phase = progress_queue.get_nowait()
        except queue.Empty:
            return
        bar.update(name, t, phase)
