"""Figures 4-8 of the paper, drawn from Results (never re-simulated).

Each function takes ``runs``, a mapping of legend label -> Result (or None for a run that
has no data: it is listed in a note inside the axes instead of drawn), and returns a
matplotlib Figure built without pyplot (Agg canvas), so it works headless and leaves any
interactive backend alone. :func:`save_png` writes it.

- Fig. 4 / 8: :func:`swing_figure`, ζ(t) and ζ̇(t) [deg, deg/s] (Section 3.2)
- Fig. 5: :func:`energy_figure`, E_kin,l(t) [J] and Agent 1's cumulative E_prop(t) [Wh]
- Fig. 6: :func:`load_factor_figure`, n_x = (g - a_l)_x/g along the primary (north) axis
- Fig. 7: :func:`ground_track_figure`, horizontal tracks, east to the right, north up
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from slungload.metrics.indicators import RAD2DEG, load_factor_history, load_kinetic_energy, swing
from slungload.report.runs import cumulative_propulsive_energy

DPI = 120
# Paper's Fig. 4 colours where it names them: 0.8 K_z yellow, 1.2 K_z blue.
VARIANT_STYLES = {
    "vc": {"color": "tab:red", "lw": 1.4},
    "ctc": {"color": "black", "lw": 1.6},
    "ctc-0.8kz": {"color": "#e0b000", "lw": 1.3, "ls": "--"},
    "ctc-1.2kz": {"color": "tab:blue", "lw": 1.3, "ls": "-."},
    "sdc": {"color": "tab:green", "lw": 1.5},  # not in the paper
}
_FALLBACK = ("tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:cyan")


def _new_figure(nrows: int, ncols: int = 1, size=(9.0, 6.5), sharex: bool = False):
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=sharex)
    return fig, axes


def _style(label: str, k: int, styles: Mapping[str, dict] | None) -> dict:
    if styles and label in styles:
        return dict(styles[label])
    return {"color": _FALLBACK[k % len(_FALLBACK)], "lw": 1.3}


def _missing(runs, notes) -> list[str]:
    """'label: why' for every run without data (listed under the title, not drawn)."""
    return [f"{lab}: {(notes or {}).get(lab, 'no data')}" for lab, r in runs.items() if r is None or len(r.t) == 0]


def _mark_t_m(ax, t_m, label, style):
    if t_m is not None and label in t_m and math.isfinite(t_m[label]):
        ax.axvline(t_m[label], color=style.get("color"), lw=0.8, ls=":", alpha=0.9)


def _finish(fig, title: str, subtitle: str | None):
    fig.suptitle(title if not subtitle else f"{title}\n{subtitle}", fontsize=11)


def _time_panels(runs, panels, title, subtitle, styles, notes, t_m, failed, size=(9.0, 6.5)):
    """Stacked panels sharing t; ``panels`` = [(y label, fn(result) -> array or None, no-data text)].

    Labels in ``failed`` get an × where their curve stops."""
    fig, axes = _new_figure(len(panels), 1, size, sharex=True)
    for p, (ylabel, signal, no_data) in enumerate(panels):
        ax = axes[p, 0]
        drawn = 0
        for k, (label, res) in enumerate(runs.items()):
            if res is None or len(res.t) == 0:
                continue
            y = signal(res)
            st = _style(label, k, styles)
            if y is None:
                continue
            ax.plot(res.t, y, label=label, **st)
            if failed and label in failed:  # where the failed run stopped
                ax.plot(res.t[-1], y[-1], "x", ms=9, mew=2, color=st.get("color"))
            _mark_t_m(ax, t_m, label, st)
            drawn += 1
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if drawn:
            ax.legend(loc="upper right", fontsize=8)
        elif no_data:
            ax.text(0.5, 0.5, no_data, transform=ax.transAxes, ha="center", va="center", color="0.35")
    axes[-1, 0].set_xlabel("time t [s]")
    missing = _missing(runs, notes)
    _finish(fig, title, "\n".join(([subtitle] if subtitle else []) + [f"not shown: {m}" for m in missing]))
    return fig


def swing_figure(runs: Mapping[str, object], title: str, subtitle: str | None = None, *,
                 styles=None, notes=None, t_m=None, failed=None) -> Figure:
    """Figs. 4 and 8: swing angle ζ [deg] and rate ζ̇ [deg/s] against time.

    Keywords shared by the time-history figures: ``styles`` (label -> plot kwargs), ``notes``
    (label -> why a run has no data), ``t_m`` (label -> maneuver time [s], drawn as a dotted
    vertical line), ``failed`` (labels of failed runs, an × where they stop).
    """
    def zeta(r):
        return swing(r)[0] * RAD2DEG

    def zeta_dot(r):
        return swing(r)[1] * RAD2DEG

    return _time_panels(runs, [(r"swing angle $\zeta$ [deg]", zeta, None), (r"swing rate $\dot\zeta$ [deg/s]", zeta_dot, None)],
                        title, subtitle, styles, notes, t_m, failed)


def energy_figure(runs: Mapping[str, object], title: str, subtitle: str | None = None, *,
                  styles=None, notes=None, t_m=None, failed=None) -> Figure:
    """Fig. 5: load kinetic energy E_kin,l(t) [J] and Agent 1's propulsive energy E_prop(t) [Wh]."""
    return _time_panels(
        runs,
        [(r"load kinetic energy $E_{kin,l}$ [J]", load_kinetic_energy, None),
         (r"Agent 1 propulsive energy $E_{prop}$ [Wh]", cumulative_propulsive_energy,
          "E_prop: no rotor data (the point-mass plant has no rotors)")],
        title, subtitle, styles, notes, t_m, failed)


def load_factor_figure(runs: Mapping[str, object], title: str, subtitle: str | None = None, *,
                       axis: int = 0, styles=None, notes=None, t_m=None, failed=None) -> Figure:
    """Fig. 6: load factor n = (g - a_l)/g along one NED axis (default 0: north, the
    direction of Test Case 1's move)."""
    name = "xyz"[axis]
    return _time_panels(runs, [(rf"load factor $n_{name} = (g - a_l)_{name}\,/\,g$ [-]",
                                lambda r: load_factor_history(r)[:, axis], None)],
                        title, subtitle, styles, notes, t_m, failed, size=(9.0, 4.2))


def ground_track_figure(runs: Mapping[str, object], title: str, subtitle: str | None = None, *,
                        waypoints=None, notes=None) -> Figure:
    """Fig. 7: horizontal tracks, one panel per run: east y_E to the right, north x_E up.

    Each panel: the reference point P_r (black dashed), the vehicles' desired positions
    P_r + d̄_i (thin dotted), vehicles 1 and 2 (solid), the load (grey) and the waypoints
    (numbered squares).
    """
    from slungload.model.geometry import trim_for

    labels = list(runs)
    fig, axes = _new_figure(1, max(1, len(labels)), size=(5.2 * max(1, len(labels)), 6.2))
    wps = None if waypoints is None else np.asarray(waypoints, dtype=float).reshape(-1, 3)
    vehicle_colors = ("tab:blue", "tab:orange")
    for k, label in enumerate(labels):
        ax = axes[0, k]
        res = runs[label]
        if res is not None and len(res.t):
            d_bar = trim_for(res.scenario).d_bar
            ax.plot(res.r_ref[:, 1], res.r_ref[:, 0], "k--", lw=1.3, label=r"reference point $P_r$")
            for i in range(res.n_vehicles):
                slot = res.r_ref + d_bar[i]
                ax.plot(slot[:, 1], slot[:, 0], ls=":", lw=1.0, color=vehicle_colors[i % 2],
                        label=rf"desired $P_r + \bar d_{i + 1}$")
                ax.plot(res.r_vehicles[:, i, 1], res.r_vehicles[:, i, 0], lw=1.5, color=vehicle_colors[i % 2],
                        label=f"vehicle {i + 1}")
            ax.plot(res.r_load[:, 1], res.r_load[:, 0], lw=1.0, color="0.5", label="load")
        else:
            ax.text(0.5, 0.5, f"{label}:\n{(notes or {}).get(label, 'no data')}", transform=ax.transAxes,
                    ha="center", va="center", color="0.35")
        if wps is not None:
            ax.plot(wps[:, 1], wps[:, 0], "s", ms=7, mfc="none", mec="tab:green", mew=1.5, label="waypoints")
            for j, w in enumerate(wps):
                ax.annotate(f"WP{j + 1}", (w[1], w[0]), textcoords="offset points", xytext=(6, 5),
                            fontsize=8, color="tab:green")
        ax.set_title(label, fontsize=10)
        ax.set_xlabel(r"east $y_E$ [m]")
        ax.set_ylabel(r"north $x_E$ [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    handles, names = {}, []
    for ax in axes[0]:
        for h, n in zip(*ax.get_legend_handles_labels()):
            if n not in handles:
                handles[n] = h
                names.append(n)
    if names:  # one legend for all panels, below them, clear of the tracks
        fig.legend([handles[n] for n in names], names, loc="outside lower center", ncol=min(4, len(names)),
                   fontsize=8)
    _finish(fig, title, subtitle)
    return fig


def save_png(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG (no matplotlib URL in the metadata) and return the path."""
    from slungload.fsio import atomic_path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:  # a killed run never leaves a half-written figure
        fig.savefig(tmp, format="png", dpi=DPI, metadata={"Software": "slungload"})
    return path
