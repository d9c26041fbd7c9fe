"""Where a sweep's runs fly: one run (:func:`fly_one`, on a worker: it returns the bytes of the
run's files and the sweeping process writes them), a local process pool (:func:`execute_local`)
or a Dask ``distributed`` cluster (:func:`check_address`, :func:`connect`, :func:`execute_dask`).
Both backends call ``on_done(name, RunOutput | exception)`` once per run, in completion order.
The sweeps themselves (grids, success, files): ``longline.tools.sweep``.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import tempfile
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import as_completed as pool_as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from longline.records.logfile import write_outputs
from longline.sim import run as sim
from mission.schema import Mission

#: seconds to wait for a Dask scheduler to answer
DASK_TIMEOUT_S = 10.0


class SweepError(ValueError):
    """A sweep that cannot start (bad definition, base mission or scheduler address): nothing
    was flown or written."""


class SchedulerUnreachable(OSError):
    """The Dask scheduler did not answer: nothing was flown or written."""


# --------------------------------------------------------------------------------------------
# one run (executes on a worker: a forked local process or a Dask worker)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunOutput:
    name: str
    summary: dict[str, Any]
    files: dict[str, bytes]  # file name → contents, for DIR/<run>/
    log: np.ndarray | None  # the full-rate log, when the sweep's plot needs it


def fly_one(m: Mission, keep_log: bool) -> RunOutput:
    """Fly ``m``; return its summary and the bytes of the files ``write_outputs`` writes
    (written to a scratch directory on the worker, then read back)."""
    r = sim.run(m)
    with tempfile.TemporaryDirectory(prefix="longline-run-") as d:
        summary = write_outputs(r, Path(d), plot=False, mcap=False)  # a sweep keeps CSV; `longline log --to-mcap` converts
        files = {p.name: p.read_bytes() for p in sorted(Path(d).iterdir()) if p.is_file()}
    return RunOutput(m.name, summary, files, r.log if keep_log else None)


def _warm(m: Mission) -> None:
    """Compile the kernel (or load it from the on-disk cache) on two steps."""
    sim.run(m, dataclasses.replace(sim.build(m), n_max=2))


# --------------------------------------------------------------------------------------------
# backends
# --------------------------------------------------------------------------------------------
OnDone = Callable[[str, "RunOutput | BaseException"], None]


def execute_local(ms: list[Mission], keep_log: bool, jobs: int, on_done: OnDone) -> None:
    """Fly ``ms`` on ``jobs`` forked processes (in this process when ``jobs`` is 1)."""
    if jobs == 1 or len(ms) == 1:
        for m in ms:
            try:
                res: RunOutput | BaseException = fly_one(m, keep_log)
            except Exception as e:  # noqa: BLE001 - reported with the run's name
                res = e
            on_done(m.name, res)
        return
    try:
        _warm(ms[0])  # forked workers inherit the compiled kernel
    except Exception:  # noqa: BLE001 - the run itself reports it, with its name
        pass
    with ProcessPoolExecutor(max_workers=min(jobs, len(ms)), mp_context=mp.get_context("fork")) as pool:
        pending = {pool.submit(fly_one, m, keep_log): m.name for m in ms}
        for f in pool_as_completed(list(pending)):
            name, exc = pending.pop(f), f.exception()
            res = exc if exc is not None else f.result()
            del f  # the written files need not stay in memory
            on_done(name, res)


def check_address(address: str) -> str:
    """A Dask scheduler address (``tcp://HOST:PORT``, or ``HOST:PORT``); ``SweepError`` if it
    cannot be one."""
    from distributed.comm import get_address_host_port, parse_address
    from distributed.comm.registry import get_backend

    a = address.strip()
    if not a:
        raise SweepError("--dask: empty scheduler address")
    try:
        scheme, _ = parse_address(a)
        get_backend(scheme)
        if scheme in ("tcp", "tls", "ws", "wss"):
            host, port = get_address_host_port(a)
            if not host or not 0 < int(port) < 65536:
                raise ValueError("needs HOST:PORT")
    except (ValueError, TypeError) as e:
        raise SweepError(f"--dask {address!r}: not a scheduler address ({e}); "
                         "expected tcp://HOST:PORT") from None
    return a


def connect(address: str, timeout_s: float = DASK_TIMEOUT_S):
    """A ``distributed.Client`` on ``address``; ``SchedulerUnreachable`` if it does not answer
    within ``timeout_s``, or has no worker within that time."""
    import distributed

    a = check_address(address)
    try:
        client = distributed.Client(a, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError) as e:
        raise SchedulerUnreachable(f"Dask scheduler {a} not reachable within {timeout_s:g} s ({e})") from None
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except (OSError, TimeoutError):
        client.close()
        raise SchedulerUnreachable(f"Dask scheduler {a} answers but has no workers "
                                   f"(none joined within {timeout_s:g} s)") from None
    return client


def execute_dask(client, ms: list[Mission], keep_log: bool, on_done: OnDone) -> None:
    """Fly ``ms`` as one Dask task each; results come back in completion order."""
    import uuid

    import distributed

    token = uuid.uuid4().hex[:8]
    pending = {client.submit(fly_one, m, keep_log, key=f"longline-{m.name}-{token}", pure=False): m.name
               for m in ms}
    try:
        for f in distributed.as_completed(list(pending), loop=client.loop):
            name = pending.pop(f)  # dropping the future lets the cluster free the result
            try:
                res: RunOutput | BaseException = f.result()
            except Exception as e:  # noqa: BLE001 - the worker's exception, re-raised here
                res = e
            del f
            on_done(name, res)
    finally:
        if pending:  # interrupted: stop what has not run
            client.cancel(list(pending))
