"""Running a campaign's trials: a local process pool, or a Ray cluster.

Both engines run tipdrake.campaign.run_spec.run_spec on picklable TrialSpecs and hand each
finished row back to this process, which writes it at once (store.write_row) and advances
the progress bar, so the table on disk never depends on which worker ran what. Local workers
use the spawn context: each imports Drake afresh (fork after Drake's threads start is
unsafe). Ray is an optional extra (tipdrake.ray_tasks).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from tipdrake.campaign.plan import TrialSpec
from tipdrake.campaign.run_spec import run_spec
from tipdrake.ray_tasks import ray_map


def run_local(
    specs: Sequence[TrialSpec], objects_dir: Path, jobs: int, on_row: Callable[[dict], None]
) -> None:
    """Run specs on `jobs` spawned processes; on_row(row) as each finishes."""
    if jobs == 1:
        for spec in specs:
            on_row(run_spec(spec, objects_dir))
        return
    context = multiprocessing.get_context("spawn")
    others = set(multiprocessing.active_children())
    with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = [pool.submit(run_spec, spec, objects_dir) for spec in specs]
        try:
            for future in cf.as_completed(futures):
                on_row(future.result())
        except BaseException:
            # Interrupted (Ctrl-C, SIGTERM) or on_row failed: a running trial's row would
            # be lost anyway, and the pool's shutdown would wait for it. Python 3.11's pool
            # has no terminate, so its workers are the children started since it opened.
            for future in futures:
                future.cancel()
            for worker in set(multiprocessing.active_children()) - others:
                worker.terminate()
            raise


def _ray_run_spec(spec: TrialSpec) -> dict:
    # A cluster's workers need not share this machine's disk: each writes the object's
    # SDF to its own temporary directory.
    return run_spec(spec, Path(tempfile.gettempdir()) / "tipdrake-campaign-objects")


def run_ray(
    specs: Sequence[TrialSpec],
    address: str | None,
    jobs: int | None,
    on_row: Callable[[dict], None],
) -> None:
    """Run specs as Ray tasks (tipdrake.ray_tasks.ray_map); on_row(row) as each finishes."""
    ray_map(_ray_run_spec, specs, address, jobs, on_row)
