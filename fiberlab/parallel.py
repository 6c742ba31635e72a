"""Dask schedulers for ``fiberlab run`` and ``fiberlab simulate``: checked before any work.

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

__all__ = ["check_scheduler", "dask_client", "CONNECT_TIMEOUT_S"]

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
