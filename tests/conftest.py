"""Fixtures shared by the tests, built on the one process harness (``longline/tools/harness.py``).

No test module imports another: what several of them need is here (fixtures) or in the harness
(plain functions: ``wait_until``, ``tail``, ``run_longline``, ``connect_plant`` ...).

Markers (declared in pyproject.toml): ``slow`` marks tests that fly processes, SITL, Docker or a
browser, so that ``pytest -m "not slow"`` is the quick subset; ``browser`` the headless-Chromium test.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Iterator

import pytest

os.environ.setdefault("MAVLINK20", "1")  # before anything imports pymavlink

from longline.tools import harness  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "mission" / "examples"


def _stopped_at_the_end(start: Callable[..., Any]) -> Iterator[Callable[..., Any]]:
    """A fixture's body: yields ``start`` wrapped so that every process it starts is stopped
    (last first) when the test ends."""
    started: list[Any] = []

    def tracked(*args: Any, **kw: Any) -> Any:
        p = start(*args, **kw)
        started.append(p)
        return p

    try:
        yield tracked
    finally:
        for p in reversed(started):
            p.stop()


@pytest.fixture
def vehicle(request: pytest.FixtureRequest) -> str:
    """A vehicle name of this test alone (Zenoh peers on the machine discover each other)."""
    return harness.vehicle_name(request.node.name)


@pytest.fixture
def udp_port() -> int:
    return harness.free_udp_port()


@pytest.fixture
def tcp_port() -> int:
    return harness.free_tcp_port()


@pytest.fixture
def rig(tmp_path: Path, vehicle: str) -> Iterator[harness.Rig]:
    """The processes of one flight (plant, companions, observers); all stopped at the end."""
    r = harness.Rig(tmp_path, vehicle)
    try:
        yield r
    finally:
        r.close()


@pytest.fixture
def plant_process(tmp_path: Path) -> Iterator[Callable[..., harness.PlantProcess]]:
    """``start(clock="realtime", extra=(), port=None)``: a ``longline plant`` child in
    ``tmp_path``; every one started is stopped at the end."""
    def start(clock: str = "realtime", extra: tuple[str, ...] | list[str] = (), port: int | None = None,
              **kw) -> harness.PlantProcess:
        return harness.PlantProcess(tmp_path, clock, extra, port=port, **kw)

    yield from _stopped_at_the_end(start)


@pytest.fixture
def companion_process(tmp_path: Path, vehicle: str) -> Iterator[Callable[..., harness.Proc]]:
    """``start(port, *args, name="companion")``: a ``longline companion`` child on the plant's
    link ``udpout://127.0.0.1:PORT`` as this test's vehicle; all stopped at the end."""
    def start(port: int, *args: str, name: str = "companion") -> harness.Proc:
        return harness.Proc.longline(name, ["companion", "--mavlink", f"udpout://127.0.0.1:{port}",
                                            "--vehicle", vehicle, *args], tmp_path / f"{name}-{vehicle}.log")

    yield from _stopped_at_the_end(start)


@pytest.fixture
def router_process(tmp_path: Path) -> Iterator[Callable[..., harness.Proc]]:
    """``start(endpoint=None, config=None)``: a ``longline router`` child that is listening
    (``.endpoint``); all stopped at the end."""
    def start(endpoint: str | None = None, config: Path | None = None, **kw) -> harness.Proc:
        return harness.start_router(tmp_path, endpoint, config, **kw)

    yield from _stopped_at_the_end(start)


@pytest.fixture
def check_png() -> Callable[..., None]:
    """``check_png(path, min_bytes=20000)``: asserts a real, non-blank PNG of at least 400x300."""
    from PIL import Image

    def check(path: Path, min_bytes: int = 20_000) -> None:
        assert path.is_file(), f"missing {path}"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
        assert path.stat().st_size > min_bytes, f"{path}: only {path.stat().st_size} bytes"
        with Image.open(path) as im:
            im.verify()
        with Image.open(path) as im:
            w, h = im.size
            assert w >= 400 and h >= 300, (w, h)
            extrema = im.convert("L").getextrema()
            assert extrema[0] < extrema[1], "blank image"

    return check
