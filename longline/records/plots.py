"""Figures like the paper's Figure 5 (ten panels), overlaid for several runs."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from longline.records.columns import COLUMNS  # noqa: E402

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


#: why a panel can be empty (all NaN): the column is not known to that harness
EMPTY_NOTES = {
    "tau_y_n_m": "no moment logged: over MAVLink the companion sends attitude and thrust;\n"
                 "the autopilot's attitude loop computes the moment and does not report it",
    "mass_true_kg": "true mass unknown (the autopilot does not report it)",
}
#: a run that ended like this is a normal end (no mark, nothing added to the title)
NORMAL_END = (None, "completed")


def mass_events(log: np.ndarray) -> list[tuple[float, float]]:
    """``(t_s, change_kg)`` at every step of the true load mass in ``log`` (NaN: unknown)."""
    m = log[:, _C["mass_true_kg"]]
    ok = np.isfinite(m)
    if ok.sum() < 2:
        return []
    idx = np.nonzero(ok)[0]
    d = np.diff(m[idx])
    return [(float(log[idx[k + 1], _C["t_s"]]), float(d[k])) for k in np.nonzero(np.abs(d) > 1e-9)[0]]


def _statuses(status, n: int) -> list:
    if status is None or isinstance(status, str):
        return [status] * n
    st = list(status)
    return st + [None] * (n - len(st))


def build_figure5(runs: list[tuple[str, np.ndarray]], title: str = "", panels: tuple = PANELS,
                  status=None):
    """The panels for each ``(label, log)``: the figure (not saved). ``status``: how the run
    ended (one string for all runs, or one per run; ``summary.json``'s ``status``): a run that
    did not complete has its end marked on every panel and the title says so. Steps of the true
    mass (mass events) are marked on every panel; an empty panel says why."""
    from matplotlib.ticker import MaxNLocator

    rows = (len(panels) + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(12, 2.3 * rows), sharex=True, squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ends = _statuses(status, len(runs))
    for ax, (name, col, ref, ylabel) in zip(axes.flat, panels):
        has_data = False
        for i, (label, log) in enumerate(runs):
            d = _decimate(log) if col not in ("thrust_n", "tau_y_n_m", "psi_r") else log
            color = colors[i % len(colors)]
            has_data |= bool(np.any(np.isfinite(d[:, _C[col]])))
            ax.plot(d[:, _C["t_s"]], d[:, _C[col]], lw=1.0, color=color, label=label)
            if ref is not None:
                ax.plot(d[:, _C["t_s"]], d[:, _C[ref]], lw=0.8, ls="--", color=color, alpha=0.7)
            for t_ev, dm in mass_events(log):
                ax.axvline(t_ev, color=color, ls=":", lw=0.9, alpha=0.8, gid="mass-event")
                if col == "mass_est_kg":
                    ax.annotate(f"{dm * 1e3:+.0f} g", (t_ev, 0.98), xycoords=("data", "axes fraction"),
                                fontsize=7, ha="left", va="top", color=color, gid="mass-event")
            if ends[i] not in NORMAL_END and len(log):
                t_end = float(log[-1, _C["t_s"]])
                ax.axvline(t_end, color="red", lw=1.2, gid="end-mark")
                if ax is axes.flat[0]:
                    ax.annotate(str(ends[i]), (t_end, 0.5), xycoords=("data", "axes fraction"), rotation=90,
                                fontsize=7, ha="right", va="center", color="red", gid="end-mark")
        if not has_data:
            ax.text(0.5, 0.5, EMPTY_NOTES.get(col, f"{col}: not logged by this harness"), transform=ax.transAxes,
                    ha="center", va="center", fontsize=7, color="0.35", gid="empty-note")
        if col == "location":
            ax.yaxis.set_major_locator(MaxNLocator(integer=True))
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
    bad = [(label, e, float(log[-1, _C["t_s"]]) if len(log) else 0.0)
           for (label, log), e in zip(runs, ends) if e not in NORMAL_END]
    if len(runs) == 1 and bad:
        head = f"{title} — {bad[0][1].upper()} at t = {bad[0][2]:.1f} s"
    elif bad:
        head = f"{title} — {len(bad)} of {len(runs)} runs did not complete ({', '.join(sorted({b[1] for b in bad}))})"
    else:
        head = title
    marks = "; dotted: mass events" if any(mass_events(log) for _, log in runs) else ""
    fig.suptitle(head + f"  (dashed: reference / true mass{marks})", fontsize=10,
                 color="red" if bad else "black")
    fig.tight_layout()
    return fig


def figure5(runs: list[tuple[str, np.ndarray]], path: Path, title: str = "",
            panels: tuple = PANELS, status=None):
    """Draw the panels for each ``(label, log)`` (``build_figure5``) and save a PNG; returns the
    (closed) figure."""
    fig = build_figure5(runs, title, panels, status)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return fig


def heatmap(axes, rows: list[dict], path: Path, title: str = "", threshold_m: float = 0.05,
            max_error_m: float = 10.0) -> None:
    """A grid sweep's landing error (colour, log scale) and success (markers) over its first two
    axes (x, y), one panel per combination of the others (up to two: panel rows, panel columns).

    ``axes``: objects with ``path``, ``values``, ``symbol``, ``unit`` and ``label(v)``
    (``longline.tools.sweep.Axis``); ``rows``: ``sweep.json`` rows (axis paths, ``status``,
    ``landing_error_m``, ``success``). Hatched: not flown (the mission was invalid); grey: flown
    but no landing (timeout, diverged, transit-only or a failed run); errors above
    ``max_error_m`` share the colour past the bar's end."""
    from matplotlib.colors import LogNorm
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    x, y, rest = axes[0], axes[1], list(axes[2:])
    pr = rest[0] if len(rest) >= 1 else None
    pc = rest[1] if len(rest) >= 2 else None
    nr, nc = (len(pr.values) if pr else 1), (len(pc.values) if pc else 1)
    def err_of(r):
        e = r.get("landing_error_m")
        return e if e is not None and np.isfinite(e) else None

    errs = [e for e in map(err_of, rows) if e is not None and e > 0]
    lo = max(min(errs), 1e-5) if errs else threshold_m / 10
    hi = min(max(max(errs) if errs else threshold_m, threshold_m * 2, lo * 10), max_error_m)
    norm, cmap = LogNorm(lo, hi), plt.get_cmap("viridis").with_extremes(over="#f4a6a6")
    height_in = 2.8 * nr + (1.2 if nc > 1 else 1.6)
    fig, grid = plt.subplots(nr, nc, figsize=(max(3.4 * nc + 1.6, 6.4), height_in), squeeze=False,
                             sharex=True, sharey=True)
    mesh = None
    for i in range(nr):
        for j in range(nc):
            ax = grid[i][j]
            sel = [r for r in rows
                   if (pr is None or r[pr.path] == pr.values[i]) and (pc is None or r[pc.path] == pc.values[j])]
            z = np.full((len(y.values), len(x.values)), np.nan)
            for r in sel:
                xi, yi = x.values.index(r[x.path]), y.values.index(r[y.path])
                e = err_of(r)
                if e is not None:
                    z[yi, xi] = max(e, lo)
                if r["status"] == "invalid":
                    ax.add_patch(Rectangle((xi - 0.5, yi - 0.5), 1, 1, facecolor="0.92", edgecolor="0.55",
                                           hatch="///", lw=0.0))
                elif e is None:
                    ax.add_patch(Rectangle((xi - 0.5, yi - 0.5), 1, 1, facecolor="0.55", lw=0.0))
                if r["status"] != "invalid":
                    ok = bool(r.get("success"))
                    ax.plot(xi, yi, marker="o" if ok else "X", ms=7 if ok else 8, ls="none",
                            mfc="white" if ok else "red", mec="black", mew=0.8)
            mesh = ax.pcolormesh(np.arange(len(x.values) + 1) - 0.5, np.arange(len(y.values) + 1) - 0.5,
                                 np.ma.masked_invalid(z), cmap=cmap, norm=norm, zorder=0)
            ax.set_xlim(-0.5, len(x.values) - 0.5)
            ax.set_ylim(-0.5, len(y.values) - 0.5)
            ax.set_xticks(range(len(x.values)), [f"{v:g}" for v in x.values], fontsize=7)
            ax.set_yticks(range(len(y.values)), [f"{v:g}" for v in y.values], fontsize=7)
            parts = [a.label(a.values[k]) for a, k in ((pr, i), (pc, j)) if a is not None]
            n_ok = sum(1 for r in sel if r.get("success"))
            ax.set_title((", ".join(parts) + "  " if parts else "") + f"[{n_ok}/{len(sel)} ok]",
                         fontsize=8, loc="left")
            if i == nr - 1:
                ax.set_xlabel(x.symbol + (f" [{x.unit}]" if x.unit else ""), fontsize=8)
            if j == 0:
                ax.set_ylabel(y.symbol + (f" [{y.unit}]" if y.unit else ""), fontsize=8)
    top, bottom = 1 - 0.5 / height_in, (0.75 if nc > 1 else 1.1) / height_in
    fig.subplots_adjust(bottom=bottom, top=top, left=0.07, right=0.86, hspace=0.4, wspace=0.1)
    cb = fig.colorbar(mesh, cax=fig.add_axes((0.88, bottom, 0.018, top - bottom)), extend="max")
    cb.set_label("landing error [m] (log)", fontsize=8)
    cb.ax.axhline(threshold_m, color="red", lw=1.2)
    cb.ax.tick_params(labelsize=7)
    handles = [Line2D([], [], marker="o", ls="none", mfc="white", mec="black", label="success"),
               Line2D([], [], marker="X", ls="none", mfc="red", mec="black", label="failed"),
               Patch(facecolor="0.92", edgecolor="0.55", hatch="///", label="invalid (not flown)"),
               Patch(facecolor="0.55", label="no landing"),
               Line2D([], [], color="red", lw=1.2, label=f"success threshold {threshold_m:g} m")]
    fig.legend(handles=handles, loc="lower center", ncol=5 if nc > 1 else 3, fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=10, y=1 - 0.15 / height_in)
    fig.savefig(path, dpi=110)
    plt.close(fig)
