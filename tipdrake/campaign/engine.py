"""Running a campaign's trials: a local process pool, or a Ray cluster.

Both engines run tipdrake.campaign.run_spec.run_spec on picklable TrialSpecs and hand each
finished row back to this process, which writes it at once (store.write_row) and advances
the progress bar, so the table on disk never depends on which worker ran what. Local workers
use the spawn context: each imports Drake afresh (fork after Drake's threads start is
unsafe). Ray is an optional extra (pip install -e ".[ray]").
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from tipdrake.campaign.plan import TrialSpec
from tipdrake.campaign.run_spec import run_spec
from tipdrake.errors import UsageError

ENGINES = ("local", "ray")


def run_local(
    specs: Sequence[TrialSpec], objects_dir: Path, jobs: int, on_row: Callable[[dict], None]
) -> None:
    """Run specs on `jobs` spawned processes; on_row(row) as each finishes."""
    if jobs == 1:
        for spec in specs:
            on_row(run_spec(spec, objects_dir))
        return
    context = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = [pool.submit(run_spec, spec, objects_dir) for spec in specs]
        try:
            for future in cf.as_completed(futures):
                on_row(future.result())
        except BaseException:
            for future in futures:
                future.cancel()
            raise


def _ray_run_spec(spec: TrialSpec) -> dict:
    # A cluster's workers need not share this machine's disk: each writes the object's
    # SDF to its own temporary directory.
    return run_spec(spec, Path(tempfile.gettempdir()) / "tipdrake-campaign-objects")


def require_ray():
    """The ray module, or a UsageError that says how to install it."""
    try:
        import ray
    except ImportError:
        raise UsageError(
            "--engine ray needs Ray: pip install -e \".[ray]\" (or pip install 'ray[default]')"
        ) from None
    return ray


def run_ray(
    specs: Sequence[TrialSpec],
    address: str | None,
    jobs: int | None,
    on_row: Callable[[dict], None],
) -> None:
    """Run specs as Ray tasks (one CPU each) on the cluster at `address` ("auto", HOST:PORT,
    or None for a local instance of `jobs` CPUs)."""
    ray = require_ray()
    started = not ray.is_initialized()
    if started:
        if address is None:
            # Ray starts its workers at nice 15 to keep its own daemons responsive; here the
            # trials are the work, and at nice 15 anything else on the machine starves them.
            os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(_ray_run_spec)
        pending = [task.remote(spec) for spec in specs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            on_row(ray.get(done[0]))
    finally:
        if started:
            ray.shutdown()
