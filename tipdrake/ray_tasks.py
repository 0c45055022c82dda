"""Ray as an optional engine: one CPU per task on a cluster or on a local instance.

Campaigns and the reproduce sweep hand their picklable work items to ray_map and get each
result back in this process as it finishes, so what they write to disk never depends on
which node ran what. Ray is an optional extra (pip install -e ".[ray]").
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from typing import Any

from tipdrake.errors import UsageError


def require_ray():
    """The ray module, or a UsageError that says how to install it."""
    try:
        import ray
    except ImportError:
        raise UsageError(
            "--engine ray needs Ray: pip install -e \".[ray]\" (or pip install 'ray[default]')"
        ) from None
    return ray


def ray_map(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    address: str | None,
    jobs: int | None,
    on_result: Callable[[Any], None],
) -> None:
    """fn(item) for every item as a Ray task of one CPU, on the cluster at `address`
    ("auto", HOST:PORT) or, with None, on a local instance of `jobs` CPUs; on_result(result)
    in this process as each finishes. Ray is shut down again if this call started it."""
    ray = require_ray()
    started = not ray.is_initialized()
    if started:
        if address is None:
            # Ray starts its workers at nice 15 to keep its own daemons responsive; here the
            # tasks are the work, and at nice 15 anything else on the machine starves them.
            os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(
                num_cpus=jobs,
                include_dashboard=False,
                log_to_driver=False,
                logging_level=logging.WARNING,
            )
        else:
            ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
    try:
        task = ray.remote(num_cpus=1)(fn)
        pending = [task.remote(item) for item in items]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            on_result(ray.get(done[0]))
    finally:
        if started:
            ray.shutdown()
