"""Shared by the atheris harnesses of this folder (docs/fuzzing.md): the generator's choices from
libFuzzer's bytes, and the harness entry point.

Each harness is a script: ``python tests/fuzz/fuzz_NAME.py [libFuzzer flags]`` (``-runs=N``,
``-max_total_time=S``, ``-seed=S``, a corpus directory, ``-artifact_prefix=DIR/``). A finding is
an exception that leaves ``TestOneInput``: atheris prints it, writes the input to
``<artifact_prefix>crash-<sha1>`` and exits non-zero; replay it with
``python tests/fuzz/fuzz_NAME.py <that file>``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import atheris  # noqa: E402

from longline.tools import fuzz as F  # noqa: E402


class AtherisDraw:
    """``longline.tools.fuzz.Draw`` from a ``FuzzedDataProvider``: libFuzzer's mutations steer the
    structure-aware generator (exhausted input reads as zeros: the generator ends)."""

    def __init__(self, fdp: "atheris.FuzzedDataProvider"):
        self.f = fdp

    def integer(self, lo: int, hi: int) -> int:
        return self.f.ConsumeIntInRange(lo, hi)

    def pick(self, seq):
        return seq[self.f.ConsumeIntInRange(0, len(seq) - 1)]

    def f32(self) -> float:
        return F.f32(self.f.ConsumeFloat())

    def f64(self) -> float:
        return self.f.ConsumeFloat()

    def blob(self, max_len: int) -> bytes:
        return self.f.ConsumeBytes(self.f.ConsumeIntInRange(0, max_len))

    def chance(self, p: float) -> bool:
        return self.f.ConsumeProbability() < p


def instrument(*functions) -> None:
    """Coverage feedback for the given functions only: instrumenting whole modules would also
    rewrite numba-compiled kernels (and pymavlink's 30,000-line dialect takes ~20 s)."""
    for f in functions:
        atheris.instrument_func(getattr(f, "__func__", f))


def main(test_one_input) -> None:
    atheris.Setup(sys.argv, test_one_input)
    atheris.Fuzz()
