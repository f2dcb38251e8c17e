"""A fleet's Dask cluster: a local one of this machine's cores, or an existing one joined by its address.

``Cluster`` gives the client the fleet submits its units to, and says what it is (for fleet.json). A
``--scheduler`` that does not answer as a Dask scheduler within its timeout (a web server, a proxy, a
file that is not a scheduler file) is one sentence (``FleetError``), never a hang or a crash.
"""

from __future__ import annotations

import contextlib
import gc
import json
import logging
import threading
from pathlib import Path
from typing import Any, Protocol

from inference.hardware import available_cores
from job.result import JobError


class FleetError(JobError):
    """The fleet could not run (no drives, a cluster that does not answer): one sentence."""


class ClusterSettings(Protocol):
    """What a cluster is made from: a ``FleetConfig``, or another command's (``roadconf compare``'s)."""

    scheduler: str | None
    workers: int | None
    threads_per_worker: int | None
    connect_timeout_s: float


class Cluster:
    """A Dask client on a local cluster of our own, or on an existing one (``FleetConfig.scheduler``)."""

    def __init__(self, config: ClusterSettings) -> None:
        from distributed import Client, LocalCluster

        self.cluster = None
        if config.scheduler:
            self.client = _connect(config.scheduler, config.connect_timeout_s)
            self.workers = len(self.client.scheduler_info().get("workers", {}))
            self.threads = config.threads_per_worker or 2
        else:
            cores = available_cores()
            self.threads = config.threads_per_worker or min(2, cores)
            self.workers = config.workers or max(1, cores // self.threads)
            self.cluster = LocalCluster(
                n_workers=self.workers,
                threads_per_worker=1,  # a task at a time per worker: its networks use ``threads``
                processes=True,
                dashboard_address=":0" if _has_dashboard() else None,
                # a failing unit is its drive's row and one sentence: Dask's own tracebacks of it are
                # not printed (a worker's "Compute Failed")
                silence_logs=logging.CRITICAL,
            )
            self.client = Client(self.cluster)
        self.dashboard = self.client.dashboard_link if _has_dashboard() else None

    def describe(self) -> dict[str, Any]:
        return {
            "scheduler": self.client.scheduler.address,
            "local": self.cluster is not None,
            "workers": self.workers,
            "threads_per_worker": self.threads,
            "dashboard": self.dashboard,
        }

    def close(self) -> None:
        with contextlib.suppress(Exception):  # closing a cluster that is going away anyway
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()


def _scheduler_address(scheduler: str) -> str:
    """The address of ``--scheduler``: as given, or read from a scheduler file (``dask scheduler
    --scheduler-file``: JSON with the address)."""
    path = Path(scheduler)
    if not path.is_file():
        return scheduler
    try:
        address = json.loads(path.read_text(encoding="utf-8")).get("address")
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        address = None
    if not isinstance(address, str) or "://" not in address:
        raise FleetError(
            f"{scheduler} is not a Dask scheduler file (the JSON `dask scheduler --scheduler-file` writes, "
            "with the scheduler's address)"
        )
    return address


def _connect(scheduler: str, timeout_s: float) -> Any:
    """A client of the scheduler at ``scheduler``, within ``timeout_s`` whatever answers there: a port
    that is not a Dask scheduler's (a web server, a proxy) is one sentence, never a hang or a crash."""
    from distributed import Client

    address = _scheduler_address(scheduler)
    made: dict[str, Any] = {}
    settled = threading.Lock()  # the client, or the caller's giving up on it: whichever comes first

    def connect() -> None:
        try:
            client = Client(address, timeout=timeout_s, set_as_default=False)
        except BaseException as exc:
            made["error"] = type(exc).__name__
            client = None
        if client is None:
            # The Client that failed is garbage held in a cycle by its traceback: finalized here, at
            # once. Left to a later collection, its __del__ (Client.close) can run inside distributed's
            # own LoopRunner lock as another Client starts, and that deadlocks (seen in the tests).
            gc.collect()
            return
        with settled:
            late = made.get("given_up", False)
            if not late:
                made["client"] = client
        if late:  # the caller has said the scheduler does not answer: nobody else will close it
            client.close()

    thread = threading.Thread(target=connect, name="roadconf-connect", daemon=True)
    thread.start()
    thread.join(timeout_s + 5.0)
    with settled:
        made["given_up"] = "client" not in made
    if "client" in made:
        return made["client"]
    why = "no answer" if thread.is_alive() else made.get("error", "no answer")
    raise FleetError(
        f"the Dask scheduler {scheduler} does not answer as one ({why} within {timeout_s:g} s); start it "
        "(`dask scheduler`), or leave --scheduler out to run on a local cluster"
    )


def _has_dashboard() -> bool:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True
