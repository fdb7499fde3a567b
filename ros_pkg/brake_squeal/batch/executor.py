"""Where chunks of batch work run: in this process, on an embedded Dask cluster, or on an
existing Dask cluster given by its scheduler's address.

Owns: :class:`Executor` (``map(fn, shared, tasks)``: ``fn(*shared, task)`` for every
task, results in task order), :func:`open_executor` (chooses and starts one) and
:func:`embedded_cluster` (a cluster of worker processes on this machine). The
noise matrix (:func:`brake_squeal.batch.dyno.run_matrix`) and the parameter studies
(:func:`brake_squeal.batch.study.run_study`) run through it.
May import: ``errors``, numba, dask.distributed (imported when a cluster is used); no ROS,
no MCAP.

Kinds
-----
``in-process``
    ``workers=1`` without a scheduler: a plain loop, no Dask (for debugging; the
    compiled kernels keep numba's threads).
``local``
    ``workers=N`` (N > 1): an embedded ``distributed.LocalCluster`` of N worker
    processes with one thread each, scheduler and workers on 127.0.0.1, no
    dashboard unless asked (it needs ``bokeh``). Start-up ~0.5-2 s (``start_s``).
``scheduler``
    ``scheduler="tcp://host:8786"``: a ``distributed.Client`` of an existing
    cluster (``dask scheduler`` / ``dask worker``); the same work, no code change.
    An unreachable scheduler, or one without workers, raises :class:`ClusterError`
    after ``connect_timeout_s``.

Every task runs ``fn(*shared, task)`` with numba limited to one thread (the workers
are the parallelism). Tasks are pure functions of their arguments, so a task a lost
worker held is simply run again elsewhere (Dask's scheduler does this), and the
results do not depend on the kind, the worker count or which worker ran what.
"""

import contextlib
import logging
import os
import time
import uuid

from brake_squeal.errors import ClusterError, ParameterError

__all__ = ["Executor", "open_executor", "embedded_cluster", "check_workers", "default_workers", "KINDS",
           "DEFAULT_CONNECT_TIMEOUT_S"]

#: The executor kinds, as reported in ``engine.kind``.
KINDS = ("in-process", "local", "scheduler")
#: Seconds to reach a scheduler (and for it to have a worker) before giving up.
DEFAULT_CONNECT_TIMEOUT_S = 10.0
_MAX_WORKERS = 256
#: Dask settings of the processes this module starts or connects from: the event-loop health
#: check every 500 ms instead of 20 ms, the memory monitor every 1 s instead of 100 ms, the
#: system monitor every 2 s, the cluster's repr every 10 s. Measured here, an idle embedded
#: cluster of 2 workers then costs 0.5 % + 0.5 % + 2 % (scheduler and client) of a core
#: instead of 3.5 % + 3.5 % + 7 %: CPU the kernels get back while the cores are saturated.
_LEAN = {"distributed.admin.tick.interval": "500ms",
         "distributed.worker.memory.monitor-interval": "1s",
         "distributed.admin.system-monitor.interval": "2s",
         "distributed.deploy.cluster-repr-interval": "10s"}


def default_workers():
    """int: CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _run_task(fn, shared, task):
    """A task on a Dask worker: one numba thread, then ``fn(*shared, task)``."""
    import numba
    numba.set_num_threads(1)
    return fn(*shared, task)


class Executor:
    """Runs tasks and returns their results in task order (see the module docstring).

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    workers : int
        Worker processes (1 in process; a cluster's count when it was reached).
    address : str or None
        The scheduler's address (None in process).
    start_s : float
        Wall time of starting or reaching the cluster [s] (0 in process).
    """

    def __init__(self, kind, workers, client=None, cluster=None, address=None, start_s=0.0):
        self.kind, self.workers, self.address, self.start_s = kind, int(workers), address, start_s
        self._client, self._cluster = client, cluster

    def map(self, fn, shared, tasks, on_progress=None):
        """``[fn(*shared, t) for t in tasks]``, run by this executor.

        Parameters
        ----------
        fn : callable
            Module-level (importable on the workers).
        shared : tuple
            Arguments common to every task (sent with each task: keep them small).
        tasks : sequence
            One argument per task.
        on_progress : callable, optional
            ``on_progress(i, result)`` as each task finishes (any order; ``i`` its index).

        Returns
        -------
        list
            The results, in the order of ``tasks``.

        Raises
        ------
        Exception
            A task's own exception (re-raised here; the other tasks are cancelled), or
            distributed's own error when the connection to the scheduler is lost.
        """
        tasks = list(tasks)
        shared = tuple(shared)
        if self._client is None:
            out = []
            for i, t in enumerate(tasks):
                out.append(fn(*shared, t))
                if on_progress:
                    on_progress(i, out[-1])
            return out
        from distributed import as_completed
        tag = f"{getattr(fn, '__name__', 'task')}-{uuid.uuid4().hex[:8]}"
        futures = [self._client.submit(_run_task, fn, shared, t, key=f"{tag}-{i}", pure=False)
                   for i, t in enumerate(tasks)]
        index = {f.key: i for i, f in enumerate(futures)}
        out = [None] * len(tasks)
        try:
            for fut in as_completed(futures, loop=self._client.loop):
                i = index[fut.key]
                out[i] = fut.result()
                if on_progress:
                    on_progress(i, out[i])
        except BaseException:
            self._client.cancel(futures)
            raise
        return out

    def close(self):
        """Disconnect (and stop an embedded cluster)."""
        client, cluster, self._client, self._cluster = self._client, self._cluster, None, None
        with contextlib.suppress(Exception):
            if client is not None:
                client.close()
        with contextlib.suppress(Exception):
            if cluster is not None:
                cluster.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def describe(self):
        """dict: ``{"kind", "workers"}`` plus ``address`` and ``start_s`` of a cluster."""
        d = {"kind": self.kind, "workers": self.workers}
        if self.kind != "in-process":
            d.update(address=self.address, start_s=round(self.start_s, 3))
        return d


def check_workers(n, name="--workers"):
    """``n`` as an int in [1, 256] (ParameterError naming ``name`` otherwise)."""
    try:
        k = int(n)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a whole number >= 1, got {n!r}") from None
    if isinstance(n, float) and n != k:
        raise ParameterError(f"{name} must be a whole number >= 1, got {n!r}")
    if not 1 <= k <= _MAX_WORKERS:
        raise ParameterError(f"{name} must be in [1, {_MAX_WORKERS}], got {k}")
    return k


def open_executor(workers=None, scheduler=None, dashboard=None,
                  connect_timeout_s=DEFAULT_CONNECT_TIMEOUT_S):
    """Start or reach where the work runs.

    Parameters
    ----------
    workers : int, optional
        1: in this process without Dask; N > 1: an embedded LocalCluster of N
        processes (default :func:`default_workers`). Not with ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler, e.g. ``tcp://127.0.0.1:8786``.
    dashboard : str, optional
        ``host:port`` of the embedded cluster's dashboard (default none; needs bokeh).
    connect_timeout_s : float
        Bound on reaching ``scheduler`` and on waiting for its first worker [s].

    Returns
    -------
    Executor
        Use it as a context manager (``close`` stops an embedded cluster).

    Raises
    ------
    ParameterError
        Bad worker count, ``workers`` with ``scheduler``, a dashboard without bokeh.
    ClusterError
        The scheduler cannot be reached or has no worker within ``connect_timeout_s``.
    """
    if scheduler is not None:
        if workers is not None:
            raise ParameterError("--workers and --scheduler exclude each other (a cluster's "
                                 "workers are its own)")
        if dashboard is not None:
            raise ParameterError("--dashboard is for the embedded cluster; an existing cluster "
                                 "serves its own")
        return _connect(str(scheduler), float(connect_timeout_s))
    workers = default_workers() if workers is None else check_workers(workers)
    if workers == 1 and dashboard is None:
        return Executor("in-process", 1)
    if dashboard is not None:
        import importlib.util
        if importlib.util.find_spec("bokeh") is None:
            raise ParameterError("--dashboard needs the bokeh package (not installed)")
    return embedded_cluster(workers, dashboard)


def _quiet_logs():
    for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker",
                 "distributed.core", "distributed.comm", "distributed.client"):
        logging.getLogger(name).setLevel(logging.ERROR)


def embedded_cluster(workers, dashboard=None):
    """An embedded Dask cluster of ``workers`` worker processes (one thread each) on loopback.

    Parameters
    ----------
    workers : int
        Worker processes (1 too: unlike ``open_executor(1)``, which runs in process).
    dashboard : str, optional
        Dashboard address (default none: no dashboard, the lean scheduler).

    Returns
    -------
    Executor
        Of kind ``local``; its ``start_s`` is the cluster's start-up time [s].
    """
    import dask
    from distributed import Client, LocalCluster    # before dask.config.set (its defaults)
    _quiet_logs()
    t0 = time.perf_counter()
    # the scheduler always runs an HTTP server (default port 8787): without a dashboard it
    # gets no routes and an ephemeral loopback port, and the workers' statistical profiler
    # (a stack sample every 10 ms, shown only by the dashboard) is off
    config = dict(_LEAN) if dashboard is not None else {
        **_LEAN, "distributed.scheduler.http.routes": [], "distributed.worker.profile.enabled": False}
    sched = None if dashboard is not None else {"dashboard": False,
                                                "dashboard_address": "127.0.0.1:0"}
    with dask.config.set(config):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=dashboard,
                               worker_dashboard_address=None, silence_logs=logging.ERROR,
                               scheduler_kwargs=sched,
                               env={"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                                    "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    try:
        client = Client(cluster, set_as_default=False)
    except BaseException:
        cluster.close()
        raise
    return Executor("local", workers, client, cluster, cluster.scheduler_address,
                    time.perf_counter() - t0)


def _connect(address, timeout_s):
    import dask
    from distributed import Client     # before dask.config.set: it adds the distributed defaults
    _quiet_logs()
    if "://" not in address:
        address = "tcp://" + address
    t0 = time.perf_counter()
    try:
        with dask.config.set(_LEAN):
            client = Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"cannot reach the Dask scheduler at {address} within "
                           f"{timeout_s:g} s ({type(exc).__name__})") from None
    try:
        left = max(0.5, timeout_s - (time.perf_counter() - t0))
        client.wait_for_workers(1, timeout=left)
    except (OSError, TimeoutError):
        client.close()
        raise ClusterError(f"the Dask scheduler at {address} has no worker after "
                           f"{timeout_s:g} s") from None
    n = len(client.scheduler_info().get("workers", {}))
    return Executor("scheduler", n, client, None, address, time.perf_counter() - t0)
