"""MCAP flight logs (longline/records/mcap_log.py, docs/logs.md): a flight of paper-mass flown
by the in-process simulator, written as log.csv and as MCAP, read back with the ``mcap``
library's own reader: every channel has its schema (JSON Schema, Foxglove's well-known names
for poses, transforms, scene and log), every message decodes and is valid for the schema's
declared fields, the samples agree with log.csv, and MCAP -> CSV -> MCAP is lossless."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap")

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    from longline.records import mcap_log as ml
    from longline.records.logfile import write_outputs
    from longline.sim import run as sim
    from mission.schema import load_mission

    out = tmp_path_factory.mktemp("mcap")
    m = load_mission(ROOT / "mission" / "examples" / "paper-mass.yaml")
    r = sim.run(m)
    summary = write_outputs(r, out, plot=False)  # writes flight.mcap beside log.csv
    columns, rows = ml.read_csv(out / "log.csv")
    path = out / "flight.mcap"
    events = ml.read_mcap(path).events
    return out, path, columns, rows, events, summary, r


def thinned(rows, columns, rate_hz):
    """The row indices a channel thinned to ``rate_hz`` keeps (first of each period, and the last)."""
    from longline.records.mcap_log import _keep

    return np.flatnonzero(_keep(rows[:, list(columns).index("t_s")], rate_hz))


def test_every_channel_has_its_schema_and_every_message_decodes(flight):
    from mcap.reader import make_reader

    from longline.records import mcap_log as ml
    from longline.records.mcap_log import TOPICS

    _, path, columns, rows, events, _, _ = flight
    with open(path, "rb") as fh:
        rd = make_reader(fh)
        summ = rd.get_summary()
        topics = {c.topic: c for c in summ.channels.values()}
        assert set(topics) == set(TOPICS)
        for topic, ch in topics.items():
            sc = summ.schemas[ch.schema_id]
            assert sc.name == TOPICS[topic] and sc.encoding == "jsonschema" and ch.message_encoding == "json"
            body = json.loads(sc.data)
            assert body["title"] == sc.name and body["type"] == "object" and body["properties"]
        counts = {summ.channels[c].topic: n for c, n in summ.statistics.channel_message_counts.items()}
        n = len(rows)
        n_pose, n_typed = len(thinned(rows, columns, ml.POSE_RATE_HZ)), len(thinned(rows, columns, ml.TYPED_RATE_HZ))
        assert counts["/longline/row"] == n
        # 100 Hz rows: the 3-D channels at 25 Hz, the typed ones at 50 Hz (docs/logs.md)
        assert n_pose == pytest.approx(n / 4, abs=2) and n_typed == pytest.approx(n / 2, abs=2)
        for topic in ("/quad/pose", "/load/pose", "/scene"):
            assert counts[topic] == n_pose, (topic, counts[topic], n_pose)
        for topic in ("/longline/cable", "/longline/setpoint", "/longline/mass", "/longline/location"):
            assert counts[topic] == n_typed, (topic, counts[topic], n_typed)
        assert counts["/tf"] == 2 * n_pose and counts["/longline/event"] == counts["/log"] == len(events) > 0
        kinds = {e["kind"] for e in events}
        assert kinds == {"location", "release"}, kinds  # paper-mass drops mass once
        assert 0 < counts["/scene/plan"] < n
        last_t = -1
        for schema, channel, message in rd.iter_messages(log_time_order=True):
            d = json.loads(message.data)
            props = json.loads(schema.data)["properties"]
            assert set(d) <= set(props), (channel.topic, set(d) - set(props))
            assert message.log_time >= last_t
            last_t = message.log_time
    with open(path, "rb") as fh:
        md = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    assert md["longline.flight"]["mission"] == "paper-mass" and "t_s" in md["longline.columns"]["columns"]
    assert md["longline.flight"]["harness"] == "sim" and md["longline.flight"]["status"] == "completed"


def test_samples_agree_with_log_csv(flight):
    from mcap.reader import make_reader

    from longline.records import mcap_log as ml
    from longline.records.columns import COLUMNS

    out, path, columns, rows, _, summary, _ = flight
    assert columns == COLUMNS
    log = ml.read_mcap(path)
    assert log.columns == COLUMNS
    assert np.array_equal(log.rows, rows, equal_nan=True), "the row channel holds log.csv exactly"
    c = {n: i for i, n in enumerate(COLUMNS)}
    # the typed channels, sample by sample, against the CSV rows
    with open(path, "rb") as fh:
        per_topic: dict[str, list] = {}
        for _, ch, msg in make_reader(fh).iter_messages(topics=["/quad/pose", "/longline/mass", "/longline/location",
                                                                "/longline/cable", "/tf"]):
            per_topic.setdefault(ch.topic, []).append((msg.log_time, json.loads(msg.data)))
    t_ns = np.round(rows[:, c["t_s"]] * 1e9).astype(np.int64)
    by_t = {int(t): i for i, t in enumerate(t_ns)}  # each message is the row of its log_time
    pose_rows, typed_rows = thinned(rows, columns, ml.POSE_RATE_HZ), thinned(rows, columns, ml.TYPED_RATE_HZ)
    assert [by_t[lt] for lt, _ in per_topic["/quad/pose"]] == list(pose_rows)
    for topic in ("/longline/mass", "/longline/location", "/longline/cable"):
        assert [by_t[lt] for lt, _ in per_topic[topic]] == list(typed_rows), topic
    for lt, d in per_topic["/quad/pose"]:
        i = by_t[lt]
        p, q = d["pose"]["position"], d["pose"]["orientation"]
        assert (p["x"], p["y"], p["z"]) == tuple(rows[i, c["quad_x_m"]:c["quad_z_m"] + 1])
        assert (q["w"], q["x"], q["y"], q["z"]) == tuple(rows[i, c["att_w"]:c["att_z"] + 1])
    for lt, d in per_topic["/longline/mass"]:
        i = by_t[lt]
        assert d["mass_est_kg"] == rows[i, c["mass_est_kg"]] and d["mass_true_kg"] == rows[i, c["mass_true_kg"]]
    for lt, d in per_topic["/longline/location"]:
        assert d["location"] == int(rows[by_t[lt], c["location"]]) and d["name"]
    for lt, d in per_topic["/longline/cable"]:
        i = by_t[lt]
        assert d["q"]["z"] == rows[i, c["q_z"]]
        assert d["angle_from_vertical_deg"] == pytest.approx(math.degrees(math.acos(min(1.0, rows[i, c["q_z"]]))))
    frames = {d["child_frame_id"] for _, d in per_topic["/tf"]}
    assert frames == {"quad", "load"}
    # the figures of summary.json from the MCAP's rows: the same flight
    assert log.rows[-1, c["mass_est_kg"]] == pytest.approx(summary["mass_final_estimate_kg"], rel=1e-8)
    assert int(log.rows[-1, c["location"]]) == summary["final_location"]
    locs = [e for e in log.events if e["kind"] == "location"]
    assert locs == ml.location_events(columns, rows)


def test_mcap_csv_round_trip_is_lossless(flight, tmp_path):
    from longline.records import mcap_log as ml

    _, path, columns, rows, events, _, _ = flight
    n = ml.mcap_to_csv(path, tmp_path / "back.csv")
    assert n == len(rows)
    cols2, rows2 = ml.read_csv(tmp_path / "back.csv")
    assert cols2 == columns and np.array_equal(rows2, rows, equal_nan=True)
    ml.csv_to_mcap(tmp_path / "back.csv", tmp_path / "again.mcap", events)
    again = ml.read_mcap(tmp_path / "again.mcap")
    assert np.array_equal(again.rows, rows, equal_nan=True) and again.events == ml.read_mcap(path).events


def test_unknown_values_are_null_and_read_back_as_nan(tmp_path):
    from longline.records import mcap_log as ml

    cols = ("t_s", "location", "quad_x_m", "mass_true_kg")
    rows = [[0.0, 1, 0.0, math.nan], [0.01, 2, 0.1, 0.5]]
    ml.write_mcap(tmp_path / "x.mcap", cols, rows, [{"t_us": 5000, "kind": "error", "text": "boom"}])
    log = ml.read_mcap(tmp_path / "x.mcap")
    assert math.isnan(log.rows[0, 3]) and log.rows[1, 3] == 0.5
    assert log.events == [{"t_s": 0.005, "kind": "error", "text": "boom"}]


def test_written_beside_the_plots_by_a_child_process(flight, tmp_path):
    """``write_flight_mcap(background=True)`` (what a flight with plots does): the same file."""
    from longline.records import mcap_log as ml
    from longline.records.logfile import write_flight_mcap

    out, path, columns, rows, events, summary, r = flight
    (tmp_path / "log.csv").write_bytes((out / "log.csv").read_bytes())
    wait = write_flight_mcap(r, tmp_path, summary, background=True)
    assert wait() == tmp_path / "flight.mcap"
    a, b = ml.read_mcap(path), ml.read_mcap(tmp_path / "flight.mcap")
    assert np.array_equal(a.rows, b.rows, equal_nan=True) and a.events == b.events and a.meta == b.meta
    assert a.counts == b.counts and a.channels == b.channels
