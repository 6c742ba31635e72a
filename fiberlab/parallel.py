"""Where the work of ``fiberlab run`` and ``fiberlab simulate`` runs: one runner for both.

:func:`run_all` runs independent calls here, in worker processes or on a Dask cluster, and
contains the death of a worker to the call that killed it.  Dask schedulers are checked
before any work:

A ``--scheduler`` value is either ``"local"`` (a local Dask cluster of worker processes) or
the address of a running scheduler (``tcp://HOST:PORT``, also ``tls://``, ``ws://``,
``wss://``, ``ucx://``).  :func:`check_scheduler` validates the text and, for an address,
connects once with a short timeout, so that a typo or an unreachable cluster is one line and
exit status 2 before the analysis, not a traceback after it.  ``dask.distributed`` is
imported only here and only when a scheduler is asked for.
"""

from __future__ import annotations

import re
import threading

from .errors import UsageError

__all__ = ["check_scheduler", "dask_client", "run_all", "CONNECT_TIMEOUT_S"]

#: Seconds allowed to reach a remote scheduler before the run is refused.
CONNECT_TIMEOUT_S = 5.0

_ADDRESS = re.compile(
    r"(?P<proto>tcp|tls|ws|wss|ucx)://(?P<host>[A-Za-z0-9_.\-\[\]:]+):(?P<port>\d{1,5})"
)


def _distributed():
    try:
        import dask.distributed as dd
    except ImportError:
        raise UsageError(
            "--scheduler needs dask.distributed, which is not installed "
            "(pip install 'fiberlab[dask]'); leave --scheduler out to use local processes"
        ) from None
    return dd


def _parse(address: str) -> str:
    if not isinstance(address, str) or not address.strip():
        raise UsageError("--scheduler: expected 'local' or tcp://HOST:PORT, got an empty value")
    address = address.strip()
    if address == "local":
        return address
    m = _ADDRESS.fullmatch(address)
    if m is None or not 0 < int(m["port"]) < 65536:
        shown = address if len(address) <= 60 else address[:57] + "..."
        raise UsageError(
            f"--scheduler {shown!r}: expected 'local' or a scheduler address "
            "tcp://HOST:PORT (port 1–65535)"
        )
    return address


def check_scheduler(address: str | None, *, timeout_s: float | None = None) -> str | None:
    """Validate a ``--scheduler`` value and reach the scheduler once.

    Parameters
    ----------
    address : str or None
        ``None`` (no Dask), ``"local"`` or ``"tcp://HOST:PORT"``.
    timeout_s : float, optional
        How long to try to connect to a remote scheduler (default :data:`CONNECT_TIMEOUT_S`).

    Returns
    -------
    str or None
        The address, stripped.

    Raises
    ------
    UsageError
        Malformed address, dask not installed, or no scheduler answering within ``timeout_s``.
    """
    if address is None:
        return None
    address = _parse(address)
    dd = _distributed()
    if address == "local":
        return address
    timeout_s = CONNECT_TIMEOUT_S if timeout_s is None else timeout_s
    # Client's own timeout bounds the TCP connect only; something that accepts and then
    # says nothing (a web server on Dask's dashboard port) or answers garbage must not hang
    # or crash the run: the whole handshake runs in a thread given timeout_s
    found = {}

    def connect():
        try:
            found["client"] = dd.Client(address, timeout=timeout_s, set_as_default=False)
        except BaseException as exc:  # whatever the handshake raises is the refusal's reason
            found["error"] = exc

    thread = threading.Thread(target=connect, name="fiberlab-scheduler-check", daemon=True)
    thread.start()
    thread.join(timeout_s + 1.0)
    if "client" not in found:
        why = type(found["error"]).__name__ if "error" in found else "no answer"
        raise UsageError(
            f"--scheduler {address}: no Dask scheduler answered within {timeout_s:g} s "
            f"({why}); is it running, and is this its address (not the dashboard's)?"
        )
    found["client"].close()
    return address


def dask_client(address: str, *, n_workers: int | None = None, timeout_s: float = 30.0):
    """A ``dask.distributed.Client`` for a checked address (a new local cluster for ``"local"``).

    Parameters
    ----------
    address : str
        ``"local"`` or a scheduler address (see :func:`check_scheduler`).
    n_workers : int, optional
        Worker processes of a local cluster (default: Dask's choice).
    timeout_s : float
        Connection timeout for a remote scheduler.

    Returns
    -------
    Client
        Closing it also closes a local cluster it started.
    """
    dd = _distributed()
    address = _parse(address)
    if address == "local":
        cluster = dd.LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=":0"
        )
        # the default client: dask.distributed.as_completed looks it up
        return _ClosingClient(dd.Client(cluster), cluster)
    return _ClosingClient(dd.Client(address, timeout=timeout_s), None)


class _ClosingClient:
    """Context manager around a Client that also closes the local cluster it owns."""

    def __init__(self, client, cluster):
        self.client = client
        self.cluster = cluster

    def __getattr__(self, name):
        return getattr(self.client, name)

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def __enter__(self):
        return self.client

    def __exit__(self, *exc):
        self.close()
        return False


def _worker_init(setup=None):
    """Signals in a worker: the parent alone handles Ctrl-C and SIGTERM (it stops the pool).

    A worker inherits the CLI's SIGTERM handler through fork; turned into an exception, the
    pool's own SIGTERM (sent when a sibling dies) would leave the worker blocked on a pipe
    nobody reads, and the run would hang.  So: default SIGTERM, ignored SIGINT, and on Linux
    the worker is killed when its parent dies (no orphans after a SIGKILL).  Then ``setup()``.
    """
    import signal

    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the parent's terminate() still applies
        pass
    if setup is not None:
        setup()


class _Direct:
    """A queue for calls run in this process: ``put`` reports at once."""

    def __init__(self, report):
        self.put = report


def run_all(
    fn,
    calls,
    *,
    done,
    lost,
    jobs=1,
    scheduler=None,
    worker_setup=None,
    mp_context=None,
    report=None,
):
    """Run ``fn(*args)`` for every ``args`` of ``calls``; hand each result to ``done``.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled to the workers).  With ``report`` it is called
        as ``fn(*args, queue=q)``, and ``q.put(message)`` reaches ``report(*message)`` in
        this process while the call runs (on Dask: ``queue=None``).
    calls : sequence of tuple
    done : callable(i, result)
        Called in this process as each call finishes, in any order.
    lost : callable(i, exception) -> result
        The result of a call whose worker died (killed, out of memory) or failed to return.
        In a process pool one dead worker breaks the whole pool: the calls it took down are
        run again one by one, each in a fresh process, so only the call that kills its
        process is lost.
    jobs : int or None
        Worker processes (1: in this process, where ``fn``'s exceptions propagate).
    scheduler : str, optional
        A checked Dask scheduler (:func:`check_scheduler`); ``jobs`` is then the size of a
        local cluster (None: Dask's choice).
    worker_setup : callable, optional
        Run once in each worker process (and on each Dask worker) before its first call.
    mp_context : str, optional
        ``"fork"``, ``"spawn"`` … for the process pool (default: the platform's).
    report : callable, optional
        Receives the progress messages ``fn`` puts on its queue.
    """
    calls = list(calls)
    if scheduler:
        _run_dask(fn, calls, done, lost, jobs, scheduler, worker_setup, report)
    elif jobs is not None and jobs > 1 and len(calls) > 1:
        _run_pool(fn, calls, done, lost, jobs, worker_setup, mp_context, report)
    else:
        queue = {"queue": _Direct(lambda msg: report(*msg))} if report else {}
        for i, args in enumerate(calls):
            done(i, fn(*args, **queue))


def _run_dask(fn, calls, done, lost, jobs, scheduler, worker_setup, report):
    from dask.distributed import as_completed

    n_local = jobs if scheduler == "local" else None  # None: Dask's choice
    with dask_client(scheduler, n_workers=n_local) as client:
        if worker_setup is not None:
            client.run(worker_setup)
        extra = {"queue": None} if report else {}
        futs = {
            client.submit(fn, *args, **extra, pure=False): i for i, args in enumerate(calls)
        }
        for fut in as_completed(futs):
            i = futs[fut]
            try:
                r = fut.result()
            except Exception as exc:  # the worker died or the call failed: this call only
                r = lost(i, exc)
            done(i, r)


def _run_pool(fn, calls, done, lost, jobs, worker_setup, mp_context, report):
    import functools
    import multiprocessing as mp
    import multiprocessing.managers
    import queue as queue_mod
    from concurrent.futures import ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context(mp_context) if mp_context else None
    init = functools.partial(_worker_init, worker_setup)

    def drain(q):
        while q is not None:
            try:
                report(*q.get_nowait())
            except queue_mod.Empty:
                return

    broken = []
    manager = mp.managers.SyncManager(ctx=ctx) if report else None
    if manager is not None:
        manager.start(_worker_init)
    try:
        q = manager.Queue() if manager is not None else None
        extra = {"queue": q} if report else {}
        pool = ProcessPoolExecutor(
            max_workers=min(jobs, len(calls)), mp_context=ctx, initializer=init
        )
        try:
            futs = {pool.submit(fn, *args, **extra): i for i, args in enumerate(calls)}
            pending = set(futs)
            while pending:
                finished, pending = wait(pending, timeout=0.2)
                drain(q)
                for fut in finished:
                    try:
                        done(futs[fut], fut.result())
                    except BrokenProcessPool:
                        broken.append(futs[fut])
                    except Exception as exc:  # the call could not return its result
                        done(futs[fut], lost(futs[fut], exc))
        except BaseException:  # Ctrl-C or SIGTERM: stop the workers now, not after their call
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()
        for i in sorted(broken):
            with ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=init) as single:
                fut = single.submit(fn, *calls[i], **extra)
                try:
                    r = fut.result()
                except Exception as exc:  # BrokenProcessPool: this call kills its process
                    r = lost(i, exc)
                drain(q)
                done(i, r)
    finally:
        if manager is not None:
            manager.shutdown()
