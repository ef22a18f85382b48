"""Figures 4-8 of the paper, drawn from Results (never re-simulated).

Each function takes ``runs``, a mapping of legend label -> Result (or None for a run that
has no data: it is listed in a note inside the axes instead of drawn), and returns a
matplotlib Figure built without pyplot (Agg canvas), so it works headless and leaves any
interactive backend alone. :func:`save_png` writes it.

- Fig. 4 / 8: :func:`swing_figure`, ζ(t) and ζ̇(t) [deg, deg/s] (Section 3.2)
- Fig. 5: :func:`energy_figure`, E_kin,l(t) [J] and Agent 1's cumulative E_prop(t) [Wh]
- Fig. 6: :func:`load_factor_figure`, n = (g - a_l)/g, every NED component
- Fig. 7: :func:`ground_track_figure`, horizontal tracks, east to the right, north up
- cable tensions (not a figure of the paper): :func:`tension_figure`, T_i(t) [N]

Sizes: at most 9.5 in wide at DPI 120 (1140 px), so report.html shows them unscaled and no
text is smaller than 9 pt. Time-history figures never let a crash spike set an axis and
never list a curve that cannot be seen (:func:`_time_panels`).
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


def _plain_label(label: str) -> str:
    """A mathtext label as plain text for captions: '$E_{kin,l}$' -> 'E_kin,l'."""
    for tex, text in (("\\dot\\zeta", "ζ̇"), ("\\zeta", "ζ"), ("\\bar ", ""), ("\\,", " "), ("$", ""), ("{", ""),
                      ("}", "")):
        label = label.replace(tex, text)
    return label


def _coincide(t_a, y_a, t_b, y_b, tol: float) -> bool:
    """Whether curve a lies under curve b within ``tol`` everywhere (same time grid)."""
    if len(t_a) != len(t_b) or not np.array_equal(t_a, t_b):
        return False
    fin = np.isfinite(y_a) & np.isfinite(y_b)
    return bool(fin.any()) and bool(np.all(fin == np.isfinite(y_a))) and float(np.max(np.abs(y_a[fin] - y_b[fin]))) <= tol


def _time_panels(runs, panels, title, subtitle, styles, notes, t_m, failed, size=(9.0, 6.5)):
    """Stacked panels sharing t; ``panels`` = [(y label, fn(result) -> array or None, no-data text)].

    What the reader is told, in the panels and in ``fig.caption_notes`` (a list of sentences
    for the figure's caption):

    - a run in ``failed`` (label -> end reason, e.g. ``{"CTC": "crashed"}``) gets an × at its
      last sample (pinned to the axis edge when that is off scale) and the legend entry
      "label: <reason> at t s";
    - y-axes span every sample of the runs that flew and the finite, pre-crash samples of the
      failed ones (:func:`~slungload.report.runplots.runs_limits`): a crash spike never sets the
      scale; where it is cut off the panel and the caption say so;
    - a curve no one can see (off scale, or drawn over by another run's identical curve) has
      no legend entry of its own: the caption names it.
    """
    from matplotlib.legend_handler import HandlerTuple

    from slungload.report.runplots import runs_limits

    failed = dict(failed) if isinstance(failed, Mapping) else {k: "failed" for k in failed or ()}
    fig, axes = _new_figure(len(panels), 1, size, sharex=True)
    caption: list[str] = []
    for p, (ylabel, signal, no_data) in enumerate(panels):
        ax = axes[p, 0]
        curves = []
        for k, (label, res) in enumerate(runs.items()):
            if res is None or len(res.t) == 0:
                continue
            y = signal(res)
            if y is None:
                continue
            curves.append((label, np.asarray(res.t, dtype=float), np.asarray(y, dtype=float),
                           _style(label, k, styles)))
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if not curves:
            if no_data:
                ax.text(0.5, 0.5, no_data, transform=ax.transAxes, ha="center", va="center", color="0.35",
                        fontsize=10)
            continue
        (lo, hi), clipped = runs_limits([(t, y, lab in failed) for lab, t, y, _ in curves])
        tol = 2e-3 * (hi - lo)  # under a line width at any figure height
        t_span = max(float(max(c[1][-1] for c in curves) - min(c[1][0] for c in curves)), 1e-9)
        entries, unseen = [], []  # entries: [handle, labels, crash (reason, t_end, y_end) or None]
        under: dict[str, list[str]] = {}  # label -> labels of the curves its own curve hides
        for j, (label, t, y, st) in enumerate(curves):
            (line,) = ax.plot(t, y, **st)
            _mark_t_m(ax, t_m, label, st)
            if label in failed:  # where the failed run stopped, pinned to the axis edge when off scale
                fin = np.flatnonzero(np.isfinite(y))
                t_end = float(t[fin[-1]]) if fin.size else float(t[-1])
                y_end = float(np.clip(y[fin[-1]], lo, hi)) if fin.size else 0.5 * (lo + hi)
                (mark,) = ax.plot([t_end], [y_end], "x", ms=10, mew=2.2, color=st.get("color"), clip_on=False,
                                  zorder=6)
                crash = (failed[label].replace("_", " "), t_end, y_end)
                # an × drawn over another run's × at the same place: one entry names both
                for e in entries:
                    c = e[2]
                    if c is not None and c[0] == crash[0] and abs(c[1] - t_end) < 5e-3 * t_span \
                            and abs(c[2] - y_end) < 1e-2 * (hi - lo):
                        entries.remove(e)
                        label = e[1] + [label]
                        break
                entries.append([(line, mark), label if isinstance(label, list) else [label], crash])
                continue
            with np.errstate(invalid="ignore"):
                in_view = bool(np.any((y >= lo) & (y <= hi)))
            cover = next((lab for lab, t2, y2, _s in curves[j + 1:]
                          if lab not in failed and _coincide(t, y, t2, y2, tol)), None)
            if cover is not None:  # drawn over by a later, identical curve: that one's entry names both
                under.setdefault(cover, []).extend(under.pop(label, []) + [label])
            elif in_view:
                entries.append([line, under.pop(label, []) + [label], None])
            else:
                unseen.append(f"{_plain_label(label)} (off scale)")
        for e in entries:
            if len(e[1]) > 1 and e[2] is None:
                caption.append(f"{_plain_label(ylabel.split('[')[0].strip())}: the curves of "
                               f"{', '.join(_plain_label(x) for x in e[1])} coincide (within 0.2 % of the axis).")
        names = [", ".join(e[1]) + (f": {e[2][0]} at {e[2][1]:.1f} s" if e[2] else " (the same curve)" if len(e[1]) > 1
                                   else "") for e in entries]
        handles = [e[0] for e in entries]
        ax.set_ylim(lo, hi)
        ax.ticklabel_format(axis="y", useOffset=False)
        if handles:
            ax.legend(handles, names, loc="best", fontsize=9, handler_map={tuple: HandlerTuple(ndivide=None)})
        what = _plain_label(ylabel.split("[")[0].strip())
        if clipped:
            off = [_plain_label(lab) for lab, t, y, _ in curves
                   if lab in failed and np.any(np.isfinite(y) & ((y < lo) | (y > hi)))]
            ax.text(0.01, 0.97, f"off scale at the crash: {', '.join(off) or 'a failed run'}",
                    transform=ax.transAxes, ha="left", va="top", fontsize=9, color="tab:red",
                    bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
            caption.append(f"{what}: the axis spans every run that flew (and the failed runs before their crash, "
                           f"widening it by at most half); {', '.join(off) or 'a failed run'} goes off scale.")
        if unseen:
            caption.append(f"{what}: not in the legend, cannot be seen: {', '.join(unseen)}.")
    axes[-1, 0].set_xlabel("time t [s]")
    missing = _missing(runs, notes)
    _finish(fig, title, "\n".join(([subtitle] if subtitle else []) + [f"not shown: {m}" for m in missing]))
    caption += [f"Not drawn: {_plain_label(m)}." for m in missing]
    fig.caption_notes = caption
    return fig


def swing_figure(runs: Mapping[str, object], title: str, subtitle: str | None = None, *,
                 styles=None, notes=None, t_m=None, failed=None) -> Figure:
    """Figs. 4 and 8: swing angle ζ [deg] and rate ζ̇ [deg/s] against time.

    Keywords shared by the time-history figures: ``styles`` (label -> plot kwargs), ``notes``
    (label -> why a run has no data), ``t_m`` (label -> maneuver time [s], drawn as a dotted
    vertical line), ``failed`` (label -> end reason of each failed run: an × where it stops,
    the reason and time in the legend). The returned Figure carries ``caption_notes``, the
    sentences a caption needs (clipped axes, curves that cannot be seen).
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
                       axes=(0, 1, 2), styles=None, notes=None, t_m=None, failed=None) -> Figure:
    """Fig. 6: load factor n = (g - a_l)/g, one panel per NED component in ``axes`` (default
    all three: north, the direction of Test Case 1's move, east and down; n_z = 1 at rest)."""
    names = {0: ("x", "north"), 1: ("y", "east"), 2: ("z", "down")}
    panels = [(rf"$n_{names[a][0]}$ ({names[a][1]}) [-]", (lambda r, a=a: load_factor_history(r)[:, a]), None)
              for a in axes]
    return _time_panels(runs, panels, title, subtitle, styles, notes, t_m, failed,
                        size=(9.0, 2.0 + 2.1 * len(panels)))


def tension_figure(runs: Mapping[str, object], title: str, subtitle: str | None = None, *,
                   styles=None, notes=None, t_m=None, failed=None) -> Figure:
    """Cable tension T_i(t) [N], one panel per cable, with the trim tension of Lemma 1 (dotted)."""
    from slungload.model.geometry import trim_for

    first = next((r for r in runs.values() if r is not None and len(r.t)), None)
    nv = first.n_vehicles if first is not None else 2
    panels = [(rf"cable {i + 1} tension $T_{i + 1}$ [N]", (lambda r, i=i: r.tension[:, i]), None) for i in range(nv)]
    fig = _time_panels(runs, panels, title, subtitle, styles, notes, t_m, failed, size=(9.0, 2.0 + 2.3 * nv))
    if first is not None:
        try:
            trim = np.broadcast_to(np.atleast_1d(np.asarray(trim_for(first.scenario).tension, dtype=float)), (nv,))
        except Exception:  # a scenario without a trim (or one per vehicle of another team): the curves alone
            trim = None
        if trim is not None:
            for i, ax in enumerate(fig.axes[:nv]):
                ax.axhline(float(trim[i]), color="0.35", ls=":", lw=1.0)
            fig.caption_notes.insert(0, "Dotted: the trim tension of Lemma 1, "
                                        + ", ".join(f"{T:.1f}" for T in dict.fromkeys(trim.tolist())) + " N.")
    return fig


def ground_track_figure(runs: Mapping[str, object], title: str, subtitle: str | None = None, *,
                        waypoints=None, notes=None, failed=None) -> Figure:
    """Fig. 7: horizontal tracks, one panel per run: east y_E to the right, north x_E up.

    Each panel: the reference point P_r (black dashed), the vehicles' desired positions
    P_r + d̄_i (thin dotted), vehicles 1 and 2 (solid), the load (grey) and the waypoints
    (numbered squares). Two panels a row (legible at page width), the legend in a free cell
    or below. A run in ``failed`` (label -> end reason) gets an × where each body stopped,
    the reason and time in its panel title, and a view set by its track before the crash.
    """
    from slungload.report.runplots import runs_limits

    from slungload.model.geometry import trim_for

    labels = list(runs)
    n = max(1, len(labels))
    ncols = 1 if n == 1 else 2  # legible at page width: at most two panels side by side
    nrows = -(-n // ncols)
    spare = nrows * ncols > n  # a free cell holds the legend
    fig, axes = _new_figure(nrows, ncols, size=(9.5, 0.8 + 5.6 * nrows + (0 if spare or n == 1 else 0.9)))
    flat = list(axes.ravel())
    wps = None if waypoints is None else np.asarray(waypoints, dtype=float).reshape(-1, 3)
    vehicle_colors = ("tab:blue", "tab:orange")
    for k, label in enumerate(labels):
        ax = flat[k]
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
            if label in (failed or {}):
                t_end = float(res.t[-1])
                bodies = [res.r_vehicles[:, i] for i in range(res.n_vehicles)] + [res.r_load]
                for b, c in zip(bodies, list(vehicle_colors[:res.n_vehicles]) + ["0.5"]):
                    fin = np.flatnonzero(np.all(np.isfinite(b), axis=1))
                    if fin.size:
                        ax.plot(b[fin[-1], 1], b[fin[-1], 0], "x", ms=10, mew=2.2, color=c, zorder=6)
                # the view: the mission (P_r, waypoints) and each body's track before its final moments
                kept = [(res.t, res.r_ref, False)] + [(res.t, b, True) for b in bodies]
                if wps is not None:
                    kept.append((np.arange(len(wps), dtype=float), wps, False))
                (xlo, xhi), cx = runs_limits([(t, b[:, 1], f) for t, b, f in kept], widen=np.inf)
                (ylo, yhi), cy = runs_limits([(t, b[:, 0], f) for t, b, f in kept], widen=np.inf)
                ax.set_xlim(xlo, xhi)
                ax.set_ylim(ylo, yhi)
                label = f"{label}: {failed[label].replace('_', ' ')} at {t_end:.1f} s"
                if cx or cy:
                    ax.text(0.01, 0.99, "view set by the track before the crash", transform=ax.transAxes,
                            ha="left", va="top", fontsize=9, color="tab:red")
        else:
            ax.text(0.5, 0.5, f"{label}:\n{(notes or {}).get(label, 'no data')}", transform=ax.transAxes,
                    ha="center", va="center", color="0.35", fontsize=10, wrap=True)
        if wps is not None:
            ax.plot(wps[:, 1], wps[:, 0], "s", ms=7, mfc="none", mec="tab:green", mew=1.5, label="waypoints")
            for j, w in enumerate(wps):
                ax.annotate(f"WP{j + 1}", (w[1], w[0]), textcoords="offset points", xytext=(6, 5),
                            fontsize=9, color="tab:green")
        ax.set_title(label, fontsize=11)
        ax.set_xlabel(r"east $y_E$ [m]")
        ax.set_ylabel(r"north $x_E$ [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    handles, names = {}, []
    for ax in flat[:len(labels)]:
        for h, nm in zip(*ax.get_legend_handles_labels()):
            if nm not in handles:
                handles[nm] = h
                names.append(nm)
    for ax in flat[len(labels):]:
        ax.axis("off")
    if names and spare:  # one legend for all panels, in the free cell
        flat[-1].legend([handles[nm] for nm in names], names, loc="center", fontsize=10, frameon=False)
    elif names:  # ... or below them, clear of the tracks
        fig.legend([handles[nm] for nm in names], names, loc="outside lower center", ncol=min(3, len(names)),
                   fontsize=9)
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
