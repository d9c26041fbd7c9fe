"""Example missions shipped with longline (the paper's scenarios and a fire-fighting run)."""

from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent


def example_files() -> list[Path]:
    return sorted(EXAMPLES.glob("*.yaml"))
