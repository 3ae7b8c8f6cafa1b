"""Running cases on Dask distributed: a local cluster of processes or a remote scheduler,
through the same code (a `Client`, futures, `as_completed`).

Each case is one task (`worker.fly_case`). A case whose task fails (its worker process died,
or it raised) is submitted once more; a second failure records it as failed. The retry is ours,
not the scheduler's, so it is the same rule on every cluster; our local cluster tells its
scheduler to give up on a task at the first lost worker (``allowed-failures = 0``) and to
give each single-threaded worker one task at a time (``worker-saturation = 1.0``), and cases
are handed out as workers free up (`run_cases`), so a worker that dies takes exactly its own
case with it. For a remote scheduler, start it with the same two settings
(``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=0`` and
``DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION=1.0``): otherwise it retries a lost case up to
its own limit (3) first.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import dask
from distributed import Client, LocalCluster, as_completed

from nsf_gcs.campaign.cases import CaseSpec
from nsf_gcs.campaign.worker import CaseResult, fly_case

__all__ = ["LOCAL_SCHEDULER_CONFIG", "MAX_ATTEMPTS", "connect", "default_workers",
           "local_cluster", "run_cases"]

log = logging.getLogger(__name__)

MAX_ATTEMPTS = 2  # a case is retried once
LOCAL_SCHEDULER_CONFIG: dict[str, Any] = {
    "distributed.scheduler.allowed-failures": 0,
    "distributed.scheduler.worker-saturation": 1.0,
}

OnDone = Callable[[CaseSpec, CaseResult, int], None]
OnFailed = Callable[[CaseSpec, str, int], None]


def default_workers() -> int:
    """One worker per core this process may run on (a lockstep flight keeps one core busy)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def local_cluster(workers: int) -> LocalCluster:
    """A cluster of `workers` single-threaded worker processes on this machine (each under a
    nanny that restarts it when it dies), with the scheduler settings above."""
    with dask.config.set(LOCAL_SCHEDULER_CONFIG):
        # The scheduler's HTTP server starts even without a dashboard: on a free port, so
        # that campaigns side by side (or a user's own cluster on 8787) do not collide.
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=":0", silence_logs=logging.ERROR)  # fmt: skip


@contextlib.contextmanager
def connect(workers: int | None = None, scheduler: str | None = None) -> Iterator[Client]:
    """A client of the scheduler at `scheduler`, or of a new local cluster of `workers`
    processes (default: one per core), closed on exit."""
    if scheduler is not None:
        with Client(scheduler, timeout="30s") as client:
            yield client
        return
    with local_cluster(workers or default_workers()) as cluster, Client(cluster) as client:
        yield client


def _key(spec: CaseSpec, attempt: int) -> str:
    # The key names the case and the attempt: on a shared scheduler's dashboard a case is
    # recognizable, and a retry is a new task rather than the failed one's result.
    return f"case-{spec.case_id}-{attempt}"


def _threads(client: Client) -> int:
    """How many cases the cluster can fly at once now (at least one, so that a scheduler
    still waiting for its workers holds a case for the first that joins)."""
    return max(1, sum(client.nthreads().values()))


def run_cases(client: Client, specs: Sequence[CaseSpec], *, on_done: OnDone,
              on_failed: OnFailed) -> None:  # fmt: skip
    """Fly `specs` on `client`'s workers; `on_done(spec, result, attempts)` as each finishes
    and `on_failed(spec, error, attempts)` for one that failed `MAX_ATTEMPTS` times, in the
    order they end.

    Cases are handed out as workers free up: no more in the scheduler's hands than the
    cluster has threads (counted again after each case, so workers that join or leave
    count). Given them all at once, the scheduler queues a group only when it holds more
    than twice as many tasks as there are threads, and otherwise assigns two to a worker,
    which a worker that dies takes with it; handed out, a worker holds one case at any
    campaign size."""
    waiting: deque[tuple[CaseSpec, int]] = deque((spec, 1) for spec in specs)
    in_flight: dict[Any, tuple[CaseSpec, int]] = {}  # by task key
    finished = as_completed()

    def hand_out() -> None:
        free = _threads(client) - len(in_flight)
        while free > 0 and waiting:
            spec, attempt = waiting.popleft()
            future = client.submit(fly_case, spec, key=_key(spec, attempt), pure=False)
            in_flight[future.key] = (spec, attempt)
            finished.add(future)
            free -= 1

    hand_out()
    try:
        for future in finished:
            spec, attempt = in_flight.pop(future.key)
            try:
                result = future.result()
            except Exception as exc:  # the worker died, or the case raised: the case's failure
                error = f"{type(exc).__name__}: {exc}"
                if attempt < MAX_ATTEMPTS:
                    log.warning("case %s failed (attempt %d: %s); retrying", spec.case_id,
                                attempt, error, exc_info=True)  # fmt: skip
                    waiting.appendleft((spec, attempt + 1))  # the next to go
                    hand_out()
                else:
                    log.error("case %s failed %d times, recorded as failed: %s", spec.case_id,
                              attempt, error, exc_info=True)  # fmt: skip
                    hand_out()
                    on_failed(spec, error, attempt)
            else:
                hand_out()  # first: the freed worker need not wait for our bookkeeping
                on_done(spec, result, attempt)
            finally:
                future.release()
    finally:
        # Interrupted (or a callback raised): nothing more runs for this campaign.
        client.cancel([f for f in finished.futures])
