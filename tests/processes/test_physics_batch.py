"""The plant's batched offboard physics (sitl_plant.server.physics_batch) is bit-for-bit the
physics of stepping one at a time (docs/performance.md)."""

from __future__ import annotations

from sitl_plant import autopilot as ap
from sitl_plant.params import PlantConfig, attitude_const, plant_const
from sitl_plant.server import physics_batch as pb


def _consts() -> ap.Consts:
    cfg = PlantConfig()
    return ap.Consts(plant_const(cfg.vehicle), attitude_const(cfg.autopilot, cfg.vehicle), cfg.modes,
                     int(round(1e6 / cfg.physics_rate_hz)))


def _flying(c: ap.Consts) -> ap.VehicleState:
    st, ok, _ = ap.arm(ap.initial(c, 0.05), True)
    assert ok
    w = ap.weight_n(st, c)
    st = ap.set_setpoint(st, ap.Setpoint((0.999, 0.02, -0.03, 0.01), (0.1, -0.2, 0.05), 1.05 * w, st.t_us))
    st, ok, _ = ap.set_mode(st, ap.MODE_OFFBOARD, c)
    assert ok
    st, events = ap.step(st, c)  # off the stand
    assert "takeoff" in events and not st.pinned
    return st


def test_batched_steps_equal_single_steps():
    c = _consts()
    st0 = _flying(c)
    one = st0
    for _ in range(40):
        one, events = ap.step(one, c)
        assert not events
    for chunks in ((40,), (4,) * 10, (1, 3, 7, 13, 16)):
        st = st0
        for k in chunks:
            st = pb.advance_offboard(st, c, k)
            assert st is not None
        assert st == one  # every float equal: the same compiled functions in the same order


def test_not_batched_outside_plain_offboard_flight():
    c = _consts()
    st = _flying(c)
    assert pb.advance_offboard(ap.initial(c, 0.05), c, 4) is None  # on its stand, disarmed
    hold, _, _ = ap.land(st, c)
    assert pb.advance_offboard(hold, c, 4) is None  # AUTO.LAND: the autopilot's own loop
    rates_only = ap.set_setpoint(st, ap.Setpoint(None, (0.0, 0.0, 0.0), st.sp.thrust_n, st.t_us))
    assert pb.advance_offboard(rates_only, c, 4) is None
    # a setpoint that goes stale within the batch: the failsafe must be stepped
    timeout_us = int(c.mp.offboard_loss_timeout_s * 1e6)
    old = ap.set_setpoint(st, ap.Setpoint(st.sp.quat_d, st.sp.w_d, st.sp.thrust_n, st.t_us - timeout_us + 2 * c.dt_us))
    assert pb.advance_offboard(old, c, 2) is not None
    assert pb.advance_offboard(old, c, 4) is None
