"""Fly a mission in the in-process simulator and replay its true quad state through the cable
estimator with degraded load fixes (``companion.estimator_eval.replay``).

    python -m longline.tools.estimator_replay [MISSION ...]    # default: paper-mass and paper-mass-realistic

prints the errors per mission for the issue's case (10 Hz fixes, 50 ms late, 2 cm noise), with
and without latency compensation, and the compiled per-step cost.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from functools import cache

import numpy as np

from companion import cable_estimator as ce
from companion.estimator_eval import Trajectory, bench_steps, replay
from companion.estimator_params import CableEstimatorParams, est_const
from longline.sim import kernel as K
from longline.sim import run as sim
from mission.examples import EXAMPLES
from mission.schema import load_mission

FIX_RATE_HZ, FIX_LATENCY_S, FIX_STD_M, SEED = 10.0, 0.05, 0.02, 1


@cache
def trajectory(name: str) -> tuple[Trajectory, float, int, object]:
    """The mission's flight at the physics rate, its physics step, control ratio and mission."""
    m = load_mission(EXAMPLES / name)
    su = sim.build(m)
    L = sim.run(m, su).log
    if m.realistic:
        thrust = L[:, K.C_ROT:K.C_ROT + 4].sum(axis=1)
        valid = (L[:, K.C_TAUT] > 0.5) & (L[:, K.C_LG] < 0.5) & (L[:, K.C_QG] < 0.5)
    else:
        thrust = L[:, K.C_F]
        valid = np.ones(len(L), dtype=bool)
    tr = Trajectory(L[:, K.C_T].copy(), L[:, K.C_PQ:K.C_PQ + 3].copy(), L[:, K.C_VQ:K.C_VQ + 3].copy(),
                    L[:, K.C_ATT:K.C_ATT + 4].copy(), thrust, L[:, K.C_PL:K.C_PL + 3].copy(),
                    L[:, K.C_VL:K.C_VL + 3].copy(), valid, L[:, K.C_MT].copy())
    return tr, su.dt_s, su.ratio, m


def const_for(m, ratio: int, dt_s: float, **over) -> ce.EstConst:
    p = CableEstimatorParams(**over)
    mp = m.companion.model
    ground = m.start.z_m if m.realistic else -math.inf  # the paper plant has no ground
    return est_const(p, mp.cable_length_m, mp.quad_mass_kg, mp.gravity_m_s2, 1.0 / (dt_s * ratio), ground)


def evaluate(name: str, **over) -> dict:
    """The issue's case on mission ``name`` (overrides: ``CableEstimatorParams`` fields)."""
    tr, dt, ratio, m = trajectory(name)
    c = const_for(m, ratio, dt, **over)
    return replay(tr, c, ratio, FIX_RATE_HZ, FIX_LATENCY_S, FIX_STD_M, SEED)


def step_cost_us(n: int = 20000) -> tuple[float, float]:
    """Compiled CPU time (process_time: robust to a busy machine) of one control step (predict +
    output) without and with a 10 Hz fix 50 ms late."""
    p = CableEstimatorParams()
    c = est_const(p, 0.75, 0.42, 9.81, 250.0)
    inp = ce.QuadInput((0.0, 0.0, 0.75), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 5.0, (0.1, 0.0, 9.81), 0.085)
    res = []
    for every in (0, 25):
        st = ce.est_init(c, 0.0, inp, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
        bench_steps(st, inp, c, 10, every)  # compile
        st = ce.est_init(c, 0.0, inp, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
        t0 = time.process_time()
        bench_steps(st, inp, c, n, every)
        res.append((time.process_time() - t0) / n * 1e6)
    return res[0], res[1]


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m longline.tools.estimator_replay",
        description=f"Fly example missions in the in-process simulator and replay their true quad state "
                    f"through the cable estimator with {FIX_RATE_HZ:g} Hz load fixes, {FIX_LATENCY_S * 1000:g} ms "
                    f"late, {FIX_STD_M * 100:g} cm noise (seed {SEED}); prints the errors and the compiled "
                    f"per-step cost.")
    ap.add_argument("missions", nargs="*", metavar="MISSION",
                    help=f"example mission file names in {EXAMPLES} (default: paper-mass.yaml "
                         f"paper-mass-realistic.yaml)")
    args = ap.parse_args(argv)
    names = args.missions or ["paper-mass.yaml", "paper-mass-realistic.yaml"]
    unknown = [n for n in names if not (EXAMPLES / n).is_file()]
    if unknown:
        ap.error(f"no such example mission: {', '.join(unknown)} (in {EXAMPLES})")
    for name in names:
        for label, over in (("imu", {}), ("thrust", {"input_source": "thrust"}),
                            ("imu, no latency compensation", {"compensate_latency": False})):
            r = evaluate(name, **over)
            print(f"{name} [{label}]: angle RMSE {r['angle_rmse_deg']:.3f} deg (max {r['angle_max_deg']:.2f}), "
                  f"load velocity RMSE {r['load_vel_rmse_m_s']:.4f} m/s, position {r['load_pos_rmse_m']:.4f} m, "
                  f"cable rate {r['cable_rate_rmse_rad_s']:.4f} rad/s, load accel {r['load_acc_rmse_m_s2']:.3f} m/s^2, "
                  f"fixes {r['n_accepted']} accepted / {r['n_rejected']} rejected, "
                  f"healthy {100 * r['healthy_fraction']:.1f} % of {r['n_scored']} scored steps")
    a, b = step_cost_us()
    print(f"compiled step: {a:.2f} us (predict + output), {b:.2f} us with a 50 ms-late fix every 25 steps")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
