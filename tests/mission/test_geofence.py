"""Geofence checks (mission/geofence.py)."""

from __future__ import annotations

from hypothesis import example, given
from hypothesis import strategies as st

from mission import geofence as gf

SQUARE = gf.LocalPolygon(((0, 0), (10, 0), (10, 10), (0, 10)), True)
U = gf.LocalPolygon(((0, 0), (10, 0), (10, 10), (7, 10), (7, 3), (3, 3), (3, 10), (0, 10)), True)  # a U
HOLE = gf.LocalCircle((5, 5), 1.0, False)


def test_inclusion_and_exclusion_points():
    f = gf.LocalFence((SQUARE,), (HOLE,))
    assert gf.inside_inclusion(f, (1, 1)) and not gf.inside_inclusion(f, (11, 1))
    assert gf.inside_inclusion(f, (10, 5))  # on the boundary: inside
    assert not gf.inside_inclusion(f, (9.5, 5), margin_m=1.0)
    assert not gf.outside_exclusions(f, (5.5, 5)) and gf.outside_exclusions(f, (5, 7))
    assert gf.inside_inclusion(gf.LocalFence(), (1e6, 1e6))


def test_segments():
    f = gf.LocalFence((SQUARE,), (HOLE,))
    assert gf.segment_crosses_exclusion(f, (1, 5), (9, 5)) == HOLE
    assert gf.segment_crosses_exclusion(f, (1, 6), (9, 6)) == HOLE  # touches the circle
    assert gf.segment_crosses_exclusion(f, (1, 6.5), (9, 6.5)) is None
    assert gf.segment_crosses_exclusion(f, (1, 6.5), (9, 6.5), margin_m=0.6) == HOLE
    u = gf.LocalFence((U,))
    assert gf.segment_leaves_inclusion(u, (1.5, 8), (8.5, 8))  # across the U's gap
    assert not gf.segment_leaves_inclusion(u, (1.5, 8), (1.5, 1))
    assert "exclusion circle 0" in gf.check_path(f, [(1, 1), (1, 5), (9, 5)])
    assert "leaves the inclusion" in gf.check_path(u, [(1.5, 8), (8.5, 8)])
    assert gf.check_path(u, [(1.5, 8), (1.5, 1), (8.5, 1), (8.5, 8)]) is None
    box = gf.LocalPolygon(((4, 4), (6, 4), (6, 6), (4, 6)), False)
    assert gf.segment_crosses_exclusion(gf.LocalFence((box,)), (0, 0), (10, 10)) == box


def test_groups_are_unions_of_intersections():
    a = gf.LocalCircle((0, 0), 2, True, group=0)
    b = gf.LocalCircle((3, 0), 2, True, group=1)
    f = gf.LocalFence((), (a, b))
    assert gf.inside_inclusion(f, (-1, 0)) and gf.inside_inclusion(f, (4, 0)) and not gf.inside_inclusion(f, (0, 3))
    assert not gf.segment_leaves_inclusion(f, (-1, 0), (4, 0))
    assert gf.segment_leaves_inclusion(f, (-1, 0), (0, 3))
    same = gf.LocalFence((), (a, b._replace(group=0)))
    assert not gf.inside_inclusion(same, (-1, 0)) and gf.inside_inclusion(same, (1.5, 0))


_C = st.floats(-20, 20).map(lambda v: round(v, 4))  # coordinates at 0.1 mm: no subnormal degeneracies


@given(_C, _C, _C, _C)
@example(20.0, 20.0, -3.9297, -3.9297)  # the diagonal through two corners (found by hypothesis)
def test_a_segment_with_an_endpoint_inside_an_exclusion_crosses_it(x1, y1, x2, y2):
    box = gf.LocalPolygon(((0, 0), (10, 0), (10, 10), (0, 10)), False)
    f = gf.LocalFence((box,))
    inside = gf.in_zone((x1, y1), box) or gf.in_zone((x2, y2), box)
    crosses = gf.segment_crosses_exclusion(f, (x1, y1), (x2, y2)) is not None
    assert crosses or not inside
    # sampling agrees: a segment that does not cross has no sample inside
    if not crosses:
        assert not any(gf.in_zone((x1 + t / 50 * (x2 - x1), y1 + t / 50 * (y2 - y1)), box) for t in range(51))
