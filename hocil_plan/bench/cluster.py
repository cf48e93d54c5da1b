"""Running benchmark runs on an existing Dask distributed cluster (``--scheduler ADDRESS``).

Why Dask distributed, not Ray
-----------------------------
* **Task shape.** A benchmark is a bag of independent, coarse (seconds-long)
  function calls with small picklable arguments and results. Dask's
  futures API (``Client.submit``, and ``Client.get_executor`` which is a
  standard :class:`concurrent.futures.Executor`) is exactly that, so the
  cluster path reuses the local pool's loop
  (:func:`hocil_plan.bench.runner.execute_tasks`) unchanged; Ray's actors,
  object store and resource scheduling are not needed.
* **Weight.** ``dask[distributed]`` is pure Python on top of tornado and
  msgpack (a few MB). Ray is a large binary wheel with its own raylet and GCS
  processes and takes seconds to start a local cluster; on a 2-core machine
  its daemons compete with the planners being timed.
* **Deployment.** A Dask cluster is ``dask scheduler`` on one host and
  ``dask worker tcp://HOST:8786 --nworkers N --nthreads 1`` on each machine
  (or an HPC/Kubernetes deployment); the address is all ``hocil bench``
  needs. Workers that die are detected and their tasks rescheduled by the
  scheduler; a task that kills workers repeatedly fails with ``KilledWorker``
  and is recorded as a crashed run.

Requirements on the workers: ``hocil`` installed (the same version) and the
suite's files (world files, scenes, meshes, URDFs) readable at the same paths
(a shared file system). Start workers with ``--nthreads 1``: a worker process
runs one benchmark run at a time anyway (OMPL's RNG is global to a process,
see :mod:`hocil_plan.bench.runner`), so more threads only queue.
"""

from __future__ import annotations

import concurrent.futures as cf
from typing import TYPE_CHECKING, Any

from hocil.errors import BenchConfigError

if TYPE_CHECKING:
    from hocil_plan.bench.runner import RunRecord, RunTask

#: Runs kept in flight per worker thread, so no worker idles between two runs.
IN_FLIGHT_PER_THREAD = 2


class DaskBackend:
    """Submit runs to a Dask scheduler.

    Parameters
    ----------
    address : str
        Scheduler address, e.g. ``tcp://10.0.0.5:8786``.
    timeout : float
        Seconds to wait for the scheduler.

    Raises
    ------
    BenchConfigError
        If ``distributed`` is not installed or the scheduler is unreachable.
    """

    def __init__(self, address: str, timeout: float = 20.0) -> None:
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - depends on the installation
            raise BenchConfigError(
                "--scheduler needs Dask distributed: pip install 'dask[distributed]'"
            ) from exc
        try:
            self.client: Any = Client(address, timeout=timeout, set_as_default=False)
        except OSError as exc:
            raise BenchConfigError(f"cannot reach the Dask scheduler at {address}: {exc}") from exc
        threads = sum(self.client.nthreads().values()) or 1
        self.capacity = IN_FLIGHT_PER_THREAD * threads
        self._executor = self.client.get_executor(pure=False)

    def submit(self, task: RunTask) -> cf.Future[RunRecord]:
        """Submit one run; the result is a standard future."""
        from hocil_plan.bench.runner import execute_run

        future: cf.Future[RunRecord] = self._executor.submit(execute_run, task)
        return future

    def restart(self) -> None:
        """Nothing to do: the scheduler reschedules the tasks of dead workers."""

    def close(self, cancel: bool) -> None:
        """Cancel what is queued (if asked) and disconnect; the cluster keeps running."""
        self._executor.shutdown(wait=not cancel)
        self.client.close()
