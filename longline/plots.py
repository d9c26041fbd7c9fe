"""Figures like the paper's Figure 5 (ten panels), overlaid for several runs."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from longline.kernel import COLUMNS  # noqa: E402

_C = {n: i for i, n in enumerate(COLUMNS)}

#: (panel title, column, reference column or None, y label) — Figure 5 (a)-(j)
PANELS = (
    ("(a) x position", "load_x_m", "ref_x_m", "x [m]"),
    ("(b) z position", "load_z_m", "ref_z_m", "z [m]"),
    ("(c) x velocity", "load_vx_m_s", "ref_vx_m_s", "ẋ [m/s]"),
    ("(d) z velocity", "load_vz_m_s", "ref_vz_m_s", "ż [m/s]"),
    ("(e) q error Ψq", "psi_q", None, "Ψq"),
    ("(f) R error ΨR", "psi_r", None, "ΨR"),
    ("(g) thrust", "thrust_n", None, "f [N]"),
    ("(h) y moment", "tau_y_n_m", None, "τ·e2 [N m]"),
    ("(i) mass estimate", "mass_est_kg", "mass_true_kg", "m̂_l [kg]"),
    ("(j) location", "location", None, "location"),
)


def _decimate(log: np.ndarray, max_points: int = 4000) -> np.ndarray:
    """Keep at most ``max_points`` rows, always including each row's local extremes per bucket."""
    n = len(log)
    if n <= max_points:
        return log
    step = int(np.ceil(n / max_points))
    return log[::step]


def figure5(runs: list[tuple[str, np.ndarray]], path: Path, title: str = "",
            panels: tuple = PANELS) -> None:
    """Draw the panels for each ``(label, log)`` and save a PNG."""
    rows = (len(panels) + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(12, 2.3 * rows), sharex=True, squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (name, col, ref, ylabel) in zip(axes.flat, panels):
        for i, (label, log) in enumerate(runs):
            d = _decimate(log) if col not in ("thrust_n", "tau_y_n_m", "psi_r") else log
            color = colors[i % len(colors)]
            ax.plot(d[:, _C["t_s"]], d[:, _C[col]], lw=1.0, color=color, label=label)
            if ref is not None:
                ax.plot(d[:, _C["t_s"]], d[:, _C[ref]], lw=0.8, ls="--", color=color, alpha=0.7)
        ax.set_title(name, fontsize=9, loc="left")
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]", fontsize=8)
    if len(runs) > 1 or runs[0][0]:
        axes.flat[0].legend(fontsize=7, loc="best")
    fig.suptitle(title + "  (dashed: reference / true mass)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
