"""``companion.node.law_box``: the law with its state kept in compiled code is the same law."""

from __future__ import annotations

from companion.controller import companion_init, companion_step
from companion.node.law_box import LawBox
from mission.compile import companion_const, start_measurement
from mission.examples import EXAMPLES
from mission.schema import load_mission


def _walk(meas, k: int):
    """The measurement moved a little each step (so the law's state changes every period)."""
    dx = 1e-4 * k
    return meas._replace(p_l=(meas.p_l[0] + dx, meas.p_l[1], meas.p_l[2] - 0.5 * dx),
                         v_l=(0.02, 0.0, -0.01), p_q=(meas.p_q[0] + dx, meas.p_q[1], meas.p_q[2] - 0.5 * dx))


def test_boxed_steps_equal_the_pure_function_bit_for_bit():
    for name in ("paper-mass.yaml", "paper-mass-realistic.yaml"):  # the paper law, the robust law
        m = load_mission(EXAMPLES / name)
        cc = companion_const(m)
        meas0 = start_measurement(m, cc)
        box = LawBox(meas0, 0.05, cc)
        st = companion_init(meas0, 0.05, cc)
        assert box.m_hat == st.m_hat and box.leg == st.auto.leg
        for k in range(300):
            meas = _walk(meas0, k)
            dt = 0.004 if k % 7 else 0.012  # late periods too
            st, sp, dg = companion_step(st, meas, dt, cc)
            bsp, bdg = box.step(meas, dt)
            assert bsp == sp and bdg == dg, (name, k)
            assert box.m_hat == st.m_hat and box.leg == st.auto.leg
        assert box.state == st, name
