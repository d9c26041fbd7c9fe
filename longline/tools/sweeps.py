"""``longline sweep NAME``: the robustness sweep (both controllers on one sampled or full grid,
``longline.tools.robustness``) or one of the grid sweeps of ``longline.tools.sweep`` (the paper's
figures). One entry for the CLI and the tests; the two modules stay apart (robustness uses the
sweep's runner, the sweep knows nothing of robustness)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from longline.tools import robustness
from longline.tools import sweep as S
from longline.tools.sweep_backends import DASK_TIMEOUT_S, check_address


def run_sweep(name: str | S.SweepDef, out: Path, jobs: int | None = None, progress: bool = True,
              dask: str | None = None, dask_timeout_s: float = DASK_TIMEOUT_S,
              mission: Path | None = None, grid: str | None = None) -> dict[str, Any]:
    """Run sweep ``name`` into ``out``; returns the ``sweep.json`` content (``SweepError`` /
    ``SchedulerUnreachable`` before anything is written)."""
    sd = S.resolve(name)
    if sd.name != "robustness" or sd is not S.SWEEPS["robustness"]:
        return S.run_sweep(sd, out, jobs, progress, dask, dask_timeout_s, mission, grid)
    if jobs is not None and jobs < 1:
        raise S.SweepError(f"jobs must be at least 1, got {jobs}")
    if dask is not None:
        dask = check_address(dask)
    return robustness.run(out, jobs, progress, dask, dask_timeout_s, mission, grid or "default")
