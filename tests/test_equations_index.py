"""docs/equations.md: every equation of the paper (1-35) has a row, and every function it names exists."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "equations.md"
ROW = re.compile(r"^\|\s*(\d+)\s*\|[^|]*\|(.*)\|\s*$")
NAME = re.compile(r"`((?:companion|sitl_plant|longline|mission)(?:\.\w+)+)`")


def rows() -> dict[int, str]:
    out = {}
    for line in DOC.read_text().splitlines():
        m = ROW.match(line)
        if m:
            out[int(m.group(1))] = m.group(2)
    return out


def resolve(dotted: str):
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_every_equation_has_a_row():
    assert sorted(rows()) == list(range(1, 36))


def test_every_named_function_exists():
    missing = []
    for eq, text in rows().items():
        for name in NAME.findall(text):
            try:
                resolve(name)
            except (ModuleNotFoundError, AttributeError) as e:
                missing.append(f"eq {eq}: {name} ({e})")
    assert not missing, "\n".join(missing)


def test_rows_without_code_say_why():
    for eq, text in rows().items():
        if not NAME.search(text):
            assert "no code" in text or "design relation" in text, f"eq {eq}: names no function and no reason"
