"""The vehicle side of the MAVLink mission protocol (sitl_plant/mission_store.py), driven as a
GCS would: upload, download, clear, set-current, retransmission; and fuzzed sequences."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from mission import items as mi
from mission.qgc_plan import read_plan
from sitl_plant import mission_store as ms

GCS = (255, 190)
OTHER = (254, 1)
EX = "mission/examples/"
CFG = ms.StoreConfig(check_item=mi.check_item, check_mission=mi.check_mission)


def plan_items():
    return read_plan(EX + "two-stop-drops.plan").items


def item_msg(it, src=GCS, seq=None, mtype=0):
    return ms.MissionItemInt(src[0], src[1], 1, 1, it.seq if seq is None else seq, it.frame, it.command, 0,
                             it.autocontinue, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mtype)


def names(out):
    return [o.NAME for o in out]


def upload(state, items, t=0, src=GCS, mtype=0):
    state, out = ms.handle(state, t, ms.MissionCount(*src, 1, 1, len(items), mtype))
    for it in items:
        assert out and out[-1].NAME == "MISSION_REQUEST_INT" and out[-1].seq == it.seq, out
        state, out = ms.handle(state, t, item_msg(it, src, mtype=mtype))
    return state, out


def same_item(stored, it):
    return all((math.isnan(a) and math.isnan(b)) if isinstance(a, float) and math.isnan(a) else a == b
               for a, b in zip((stored.seq, stored.frame, stored.command, stored.param1, stored.param2, stored.param3,
                                stored.param4, stored.x, stored.y, stored.z, stored.autocontinue),
                               (it.seq, it.frame, it.command, it.param1, it.param2, it.param3, it.param4, it.x,
                                it.y, it.z, it.autocontinue)))


def test_upload_then_download_gives_the_same_items():
    its = plan_items()
    s, out = upload(ms.new_store(CFG), its)
    ack = out[0]
    assert ack.NAME == "MISSION_ACK" and ack.type == ms.ACCEPTED and ack.opaque_id != 0
    assert names(out)[1] == "MISSION_CURRENT" and out[1].total == len(its)
    assert len(ms.items(s)) == len(its) and ms.consistent(s)
    s, out = ms.handle(s, 10, ms.MissionRequestList(*GCS, 1, 1, 0))
    assert out == [ms.OutCount(*GCS, len(its), 0, ack.opaque_id)]
    got = []
    for i in range(len(its)):
        s, out = ms.handle(s, 11, ms.MissionRequestInt(*GCS, 1, 1, i, 0))
        assert names(out) == ["MISSION_ITEM_INT"] and out[0].target_system == GCS[0]
        got.append(out[0])
    assert all(same_item(g, it) for g, it in zip(got, its))
    assert got[0].current == 1 and not any(g.current for g in got[1:])
    s, out = ms.handle(s, 12, ms.MissionAckIn(*GCS, 1, 1, ms.ACCEPTED, 0))
    assert s.txn is None and out == []


def test_clear_set_current_and_reached():
    s, _ = upload(ms.new_store(CFG), plan_items())
    s, out, ok = ms.set_current(s, 4)
    assert ok and out[0].seq == 4
    s, out = ms.handle(s, 0, ms.MissionSetCurrent(*GCS, 1, 1, 99))
    assert names(out) == ["STATUSTEXT"] and s.current_seq == 4
    s, out = ms.mark_reached(s, 4)
    assert names(out) == ["MISSION_ITEM_REACHED", "MISSION_CURRENT"] and out[1].seq == 5
    s, out = ms.handle(s, 0, ms.MissionClearAll(*GCS, 1, 1, 0))
    assert out[0].type == ms.ACCEPTED and ms.items(s) == () and s.current_seq == 0
    s, out = ms.handle(s, 0, ms.MissionRequestList(*GCS, 1, 1, 0))
    assert out[0].count == 0 and s.txn is None


def test_an_empty_count_clears():
    s, _ = upload(ms.new_store(CFG), plan_items())
    s, out = ms.handle(s, 0, ms.MissionCount(*GCS, 1, 1, 0, 0))
    assert out[0].type == ms.ACCEPTED and ms.items(s) == ()


def test_a_refused_item_names_it_and_keeps_the_old_mission():
    good = plan_items()
    s, _ = upload(ms.new_store(CFG), good)
    bad = list(good)
    bad[3] = bad[3]._replace(command=183)  # DO_SET_SERVO
    s, out = upload(s, bad[:4])
    ack, text = out
    assert ack.type == mi.UNSUPPORTED and text.text.startswith("item 3") and "SERVO" in text.text
    assert ms.items(s) == ms.items(upload(ms.new_store(CFG), good)[0]) and s.txn is None
    for field, value, code in (("x", 91 * 10**7, mi.INVALID_PARAM5_X), ("y", -181 * 10**7, mi.INVALID_PARAM6_Y),
                               ("z", math.nan, mi.INVALID_PARAM7), ("frame", 11, mi.UNSUPPORTED_FRAME),
                               ("param1", -1.0, mi.INVALID_PARAM1)):
        b = list(good)
        b[2] = b[2]._replace(**{field: value})
        s2, out = upload(s, b[:3])
        assert out[0].type == code, (field, out)
        assert ms.items(s2) == ms.items(s)


def test_a_mission_without_an_end_is_refused_at_the_last_item():
    its = plan_items()[:-1]
    s, out = upload(ms.new_store(CFG), its)
    assert out[0].type == mi.INVALID and ms.items(s) == ()


def test_huge_count_and_unknown_type():
    s = ms.new_store(CFG)
    s, out = ms.handle(s, 0, ms.MissionCount(*GCS, 1, 1, 60000, 0))
    assert out[0].type == ms.NO_SPACE and s.txn is None
    s, out = ms.handle(s, 0, ms.MissionCount(*GCS, 1, 1, 3, 7))
    assert out[0].type == ms.UNSUPPORTED


def test_retransmission_then_abandon():
    its = plan_items()
    s, out = ms.handle(ms.new_store(CFG), 0, ms.MissionCount(*GCS, 1, 1, len(its), 0))
    s, out = ms.handle(s, 1000, item_msg(its[0]))
    assert out[-1].seq == 1
    t, sent = 1000, 0
    while True:
        t += 50_000
        s, out = ms.tick(s, t)
        if out and out[0].NAME == "MISSION_REQUEST_INT":
            assert out[0].seq == 1
            sent += 1
        elif out:
            break
    assert sent == CFG.params.retries and out[0].type == ms.CANCELLED and s.txn is None and ms.items(s) == ()


def test_gaps_are_re_requested_duplicates_dropped_lost_ack_answered():
    its = plan_items()
    s, out = ms.handle(ms.new_store(CFG), 0, ms.MissionCount(*GCS, 1, 1, len(its), 0))
    s, out = ms.handle(s, 0, ms.MissionCount(*GCS, 1, 1, len(its), 0))  # repeated count
    assert out[0].seq == 0
    s, out = ms.handle(s, 0, item_msg(its[2]))  # a gap
    assert out[0].NAME == "MISSION_REQUEST_INT" and out[0].seq == 0
    s, out = ms.handle(s, 0, item_msg(its[0]))
    s, out = ms.handle(s, 0, item_msg(its[0]))  # duplicate
    assert out == []
    s, out = ms.handle(s, 0, item_msg(its[1], seq=len(its) + 3))  # beyond the count
    assert out[0].type == ms.INVALID_SEQUENCE and ms.items(s) == ()
    s, out = upload(s, its)
    s, out = ms.handle(s, 1, item_msg(its[-1]))  # our ACK was lost: the last item again
    assert out[0].type == ms.ACCEPTED and len(ms.items(s)) == len(its)


def test_another_partner_is_denied_and_lock_denies():
    its = plan_items()
    s, _ = ms.handle(ms.new_store(CFG), 0, ms.MissionCount(*GCS, 1, 1, len(its), 0))
    s, out = ms.handle(s, 0, ms.MissionCount(*OTHER, 1, 1, 2, 0))
    assert out[0].type == ms.DENIED and out[0].target_system == OTHER[0]
    s, out = ms.handle(s, 0, ms.MissionRequestList(*OTHER, 1, 1, 0))
    assert out[0].type == ms.DENIED
    s, out = ms.handle(s, 0, ms.MissionAckIn(*GCS, 1, 1, ms.CANCELLED, 0))  # the GCS cancels
    assert s.txn is None
    s = ms.lock(s, True)
    s, out = ms.handle(s, 0, ms.MissionCount(*GCS, 1, 1, len(its), 0))
    assert out[0].type == ms.DENIED
    s, out = ms.handle(s, 0, ms.MissionClearAll(*GCS, 1, 1, 0))
    assert out[0].type == ms.DENIED


def test_fence_and_mission_are_stored_apart():
    from mission.qgc_plan import fence_items

    plan = read_plan(EX + "delivery-payload-place.plan")
    s, out = upload(ms.new_store(CFG), plan.items)
    assert out[0].type == ms.ACCEPTED
    f = fence_items(plan.fence)
    s, out = upload(s, f, mtype=ms.FENCE)
    assert out[0].type == ms.ACCEPTED, out
    assert len(ms.items(s, ms.FENCE)) == len(f) and len(ms.items(s)) == len(plan.items)
    s, out = ms.handle(s, 0, ms.MissionClearAll(*GCS, 1, 1, ms.FENCE))
    assert ms.items(s, ms.FENCE) == () and len(ms.items(s)) == len(plan.items)


def test_incoming_from_pymavlink_fields():
    from pymavlink.dialects.v20 import common as mav

    m = mav.MAVLink_mission_item_message(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, 47.5, 8.5, 10.0, 0)
    t = ms.incoming("MISSION_ITEM", m.to_dict(), 255, 190)
    assert isinstance(t, ms.MissionItemInt) and t.x == 475000000 and t.y == 85000000
    c = ms.incoming("MISSION_COUNT", mav.MAVLink_mission_count_message(1, 1, 4, 0).to_dict(), 255, 190)
    assert c == ms.MissionCount(255, 190, 1, 1, 4, 0)
    assert ms.incoming("HEARTBEAT", {}, 1, 1) is None
    out = ms.OutAck(255, 190, 0, 0, 7)
    fields = {k: v for k, v in out._asdict().items() if k in mav.MAVLink_mission_ack_message.fieldnames}
    assert getattr(mav, f"MAVLink_{out.NAME.lower()}_message")(**fields).type == 0


# --- fuzzed sequences ------------------------------------------------------------------------
_good = None


def _msgs():
    global _good
    _good = _good or plan_items()
    n = len(_good)
    src = st.sampled_from([GCS, OTHER, (1, 1)])
    item = st.builds(lambda i, s, seq, mt, junk: item_msg(_good[i]._replace(**junk), s, seq, mt),
                     st.integers(0, n - 1), src, st.integers(-2, n + 2), st.sampled_from([0, 0, 0, 1, 5]),
                     st.fixed_dictionaries({}, optional={
                         "x": st.integers(-2**31, 2**31 - 1), "z": st.floats(allow_nan=True),
                         "command": st.integers(0, 65535), "frame": st.integers(0, 30),
                         "param3": st.floats(allow_nan=True, allow_infinity=True)}))
    count = st.builds(lambda s, c, mt: ms.MissionCount(*s, 1, 1, c, mt), src,
                      st.one_of(st.just(n), st.integers(-5, 70000)), st.sampled_from([0, 0, 1, 2, 9, 255]))
    other = st.one_of(
        st.builds(lambda s, mt: ms.MissionRequestList(*s, 1, 1, mt), src, st.sampled_from([0, 1, 3])),
        st.builds(lambda s, q: ms.MissionRequestInt(*s, 1, 1, q, 0), src, st.integers(-3, n + 3)),
        st.builds(lambda s, r: ms.MissionAckIn(*s, 1, 1, r, 0), src, st.integers(0, 20)),
        st.builds(lambda s, mt: ms.MissionClearAll(*s, 1, 1, mt), src, st.sampled_from([0, 1, 255, 4])),
        st.builds(lambda s, q: ms.MissionSetCurrent(*s, 1, 1, q), src, st.integers(-2, n + 2)),
        st.builds(lambda s: ms.MissionCount(*s, 2, 1, 3, 0), src))  # for another vehicle
    return st.lists(st.tuples(st.one_of(item, item, count, other), st.integers(0, 2_000_000)), max_size=60)


@settings(max_examples=120, deadline=None)
@given(st.data())
def test_fuzzed_sequences_never_raise_nor_half_store(data):
    seqs = data.draw(_msgs())
    s = ms.new_store(CFG)
    s, _ = upload(s, _good)
    valid = {ms.items(s)}
    t = 0
    for msg, dt in seqs:
        t += dt
        before = ms.items(s)
        s, out = ms.handle(s, t, msg)
        s, out2 = ms.tick(s, t)
        assert ms.consistent(s)
        for o in out + out2:
            assert hasattr(o, "NAME")
        now = ms.items(s)
        if now != before:
            # a change is a whole accepted mission (every item passed the rules) or a clear
            assert now == () or (mi.check_mission(now) is None and all(mi.check_item(i) is None for i in now))
            valid.add(now)
