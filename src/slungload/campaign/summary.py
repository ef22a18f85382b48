"""Summaries of a campaign table: statistics per controller, figures, and summary.md.

Statistics are over the runs that did not fail (failures are counted, and listed, apart).
Because every controller flies sample k with the same draws and noise, controllers are also
compared pairwise, sample by sample (mean of the paired difference and its standard error).
"""
from __future__ import annotations

import functools
import inspect
import re
from pathlib import Path

import numpy as np
import pandas as pd

from slungload.campaign.execute import FIXED_COLUMNS, TAIL_COLUMNS
from slungload.campaign.spec import CampaignSpec, _plain
from slungload.fsio import atomic_path, atomic_write_text

PERCENTILES = (5, 25, 50, 75, 95)


def param_columns(table: pd.DataFrame, spec: CampaignSpec) -> list[str]:
    """Columns holding varied values (a vector field gives one column per component)."""
    paths = [v.path for v in spec.variations]
    return [c for c in table.columns if any(c == p or c.startswith(p + "[") for p in paths)]


def indicator_columns(table: pd.DataFrame, spec: CampaignSpec) -> list[str]:
    fixed = set(FIXED_COLUMNS) | set(TAIL_COLUMNS) | set(param_columns(table, spec))
    return [c for c in table.columns if c not in fixed and pd.api.types.is_numeric_dtype(table[c])]


def _label(indicator: str) -> str:
    """'zeta_max [deg]' when the metrics module knows the unit."""
    try:
        from slungload.metrics.indicators import INDICATOR_UNITS
    except ImportError:
        return indicator
    unit = INDICATOR_UNITS.get(indicator)
    return f"{indicator} [{unit}]" if unit else indicator


_UNIT_RE = re.compile(r"\[([^\]_,]{1,16})\]")  # '[kg]', '[N s/m]'; not '[J11, J22]' nor '[K_delta K_eps]'



@functools.lru_cache(maxsize=None)
def _field_units(cls) -> dict:
    """{field: unit} of a scenario section, read from the ``# ... [unit]`` comments of its fields
    (scenario/spec.py, scenario/gains.py write every unit there; ``[-]``: dimensionless)."""
    try:
        lines = inspect.getsource(cls).splitlines()
    except (OSError, TypeError):
        return {}
    out = {}
    for line in lines:
        m = re.match(r"\s+(\w+)\s*:[^#]*#(.*)$", line)
        if m:
            units = _UNIT_RE.findall(m.group(2))
            if units:
                out[m.group(1)] = units[-1].strip()
    return out


def field_unit(path: str) -> str | None:
    """The unit of a dotted scenario field (``payload.mass`` -> 'kg', ``initial.load_offset[1]`` -> 'm')."""
    from slungload.scenario.loader import SECTIONS

    sec, _, name = re.sub(r"\[\d+\]", "", path).partition(".")
    cls = SECTIONS.get(sec)
    return _field_units(cls).get(name) if cls is not None and name else None


def _param_label(path: str) -> str:
    """'payload.mass [kg]'; 'gains.kz_scale [-]'; the bare path when no unit is written."""
    unit = field_unit(path)
    return f"{path} [{unit}]" if unit else path


def _ok(table: pd.DataFrame) -> pd.DataFrame:
    return table[~table["failed"].astype(bool)] if len(table) else table


def summarize(table: pd.DataFrame, spec: CampaignSpec) -> pd.DataFrame:
    """One row per (controller, indicator): n, mean, std, min, percentiles, max of successful runs."""
    rows = []
    ok = _ok(table)
    for c in spec.controllers:
        sub = ok[ok["controller"] == c] if len(ok) else ok
        for ind in indicator_columns(table, spec):
            x = sub[ind].to_numpy(dtype=float) if len(sub) else np.zeros(0)
            x = x[np.isfinite(x)]
            stats = {"controller": c, "indicator": ind, "n": int(x.size)}
            if x.size:
                stats.update(mean=x.mean(), std=x.std(ddof=1) if x.size > 1 else np.nan, min=x.min())
                stats.update({f"p{q}": v for q, v in zip(PERCENTILES, np.percentile(x, PERCENTILES))})
                stats["max"] = x.max()
            rows.append(stats)
    cols = ["controller", "indicator", "n", "mean", "std", "min"] + [f"p{q}" for q in PERCENTILES] + ["max"]
    return pd.DataFrame(rows).reindex(columns=cols)


def paired_differences(table: pd.DataFrame, spec: CampaignSpec) -> pd.DataFrame:
    """Controller minus the first controller, matched on (grid point, sample), per indicator."""
    rows = []
    ok = _ok(table)
    if len(spec.controllers) < 2 or not len(ok):
        return pd.DataFrame(columns=["controller", "reference", "indicator", "n", "mean_diff", "stderr"])
    ref = spec.controllers[0]
    for ind in indicator_columns(table, spec):
        wide = ok.pivot_table(index=["grid_point", "sample"], columns="controller", values=ind, aggfunc="first")
        for c in spec.controllers[1:]:
            if c not in wide or ref not in wide:
                continue
            d = (wide[c] - wide[ref]).to_numpy(dtype=float)
            d = d[np.isfinite(d)]
            se = d.std(ddof=1) / np.sqrt(d.size) if d.size > 1 else np.nan
            rows.append({"controller": c, "reference": ref, "indicator": ind, "n": int(d.size),
                         "mean_diff": d.mean() if d.size else np.nan, "stderr": se})
    return pd.DataFrame(rows, columns=["controller", "reference", "indicator", "n", "mean_diff", "stderr"])


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", s)


def plot_distributions(table: pd.DataFrame, spec: CampaignSpec, folder: Path) -> list[Path]:
    """One PNG per indicator: box plot and the individual runs, per controller."""
    from matplotlib.figure import Figure  # no pyplot: no global figure state, no GUI backend

    ok = _ok(table)
    paths = []
    rng = np.random.default_rng(0)  # jitter of the dots only
    for ind in indicator_columns(table, spec):
        data = [ok.loc[ok["controller"] == c, ind].to_numpy(dtype=float) for c in spec.controllers]
        data = [x[np.isfinite(x)] for x in data]
        if not any(x.size for x in data):
            continue
        fig = Figure(figsize=(1.6 + 1.4 * len(data), 3.6), layout="constrained")
        ax = fig.subplots()
        pos = np.arange(1, len(data) + 1)
        ax.boxplot([x if x.size else [np.nan] for x in data], positions=pos, widths=0.5, showfliers=False)
        for p, x in zip(pos, data):
            ax.plot(p + rng.uniform(-0.15, 0.15, x.size), x, ".", alpha=0.5, ms=4)
        ax.set_xticks(pos, [f"{c}\n(n={x.size})" for c, x in zip(spec.controllers, data)])
        ax.set_ylabel(_label(ind))
        ax.set_title(f"{spec.name}: {ind}", fontsize=10)
        ax.grid(alpha=0.3)
        path = folder / f"dist-{_slug(ind)}.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        paths.append(path)
    return paths


def plot_versus_parameters(table: pd.DataFrame, spec: CampaignSpec, folder: Path) -> list[Path]:
    """One PNG per indicator: the indicator against each varied value, one colour per controller."""
    from matplotlib.figure import Figure

    ok = _ok(table)
    params = [p for p in param_columns(table, spec) if ok[p].nunique() > 1] if len(ok) else []
    paths = []
    if not params:
        return paths
    for ind in indicator_columns(table, spec):
        if not np.isfinite(ok[ind].to_numpy(dtype=float)).any():
            continue
        fig = Figure(figsize=(3.4 * len(params), 3.2), layout="constrained")
        axes = np.atleast_1d(fig.subplots(1, len(params), sharey=True))
        for ax, p in zip(axes, params):
            numeric = pd.api.types.is_numeric_dtype(ok[p])
            cats = sorted(ok[p].astype(str).unique()) if not numeric else None
            for c in spec.controllers:
                sub = ok[ok["controller"] == c]
                x = sub[p].to_numpy(dtype=float) if numeric else sub[p].astype(str).map(cats.index).to_numpy()
                ax.plot(x, sub[ind].to_numpy(dtype=float), ".", alpha=0.6, ms=4, label=c)
            if not numeric:
                ax.set_xticks(range(len(cats)), cats)
            ax.set_xlabel(_param_label(p))
            ax.grid(alpha=0.3)
        axes[0].set_ylabel(_label(ind))
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside right upper", fontsize=8)  # beside the axes: hides no run
        fig.suptitle(f"{spec.name}: {ind} against the varied values", fontsize=10)
        path = folder / f"vs-{_slug(ind)}.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        paths.append(path)
    return paths


def _fmt(x) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    return f"{x:.4g}"


def write_summary(table: pd.DataFrame, spec: CampaignSpec, out: Path, *, n_runs: int, plots: bool = True) -> None:
    """Write summary.csv, paired.csv, plots/*.png and summary.md into ``out``."""
    out = Path(out)
    stats = summarize(table, spec)
    with atomic_path(out / "summary.csv") as tmp:
        stats.to_csv(tmp, index=False)
    paired = paired_differences(table, spec)
    with atomic_path(out / "paired.csv") as tmp:
        paired.to_csv(tmp, index=False)
    figures: list[Path] = []
    if plots and len(table):
        folder = out / "plots"
        folder.mkdir(exist_ok=True)
        figures = plot_distributions(table, spec, folder) + plot_versus_parameters(table, spec, folder)

    lines = [f"# Campaign {spec.name}", ""]
    if spec.description:
        lines += [spec.description, ""]
    lines += [f"- base scenario: `{spec.scenario}` (model {spec.base.model}), source `{spec.source}`",
              f"- controllers: {', '.join(spec.controllers)}; mode: {' + '.join(spec.modes)}; "
              f"samples: {spec.samples}; grid points: {spec.n_grid_points}; campaign seed: {spec.seed}",
              "- varied: " + (", ".join(f"`{v.path}` {v.kind} {_args(v)}" for v in spec.variations) or "nothing"),
              "- overrides: " + (", ".join(f"`{k}` = {v!r}" for k, v in spec.overrides.items()) or "none"),
              f"- runs stored: {len(table)} of {n_runs}; spec hash `{spec.spec_hash[:12]}`", ""]
    if len(table):
        lines += ["## Runs per controller", "", "| controller | runs | failed | by reason | mean wall time [s] |",
                  "|---|---|---|---|---|"]
        for c in spec.controllers:
            sub = table[table["controller"] == c]
            bad = sub[sub["failed"].astype(bool)]
            reasons = ", ".join(f"{k}: {v}" for k, v in bad["end_reason"].value_counts().items()) or "-"
            lines.append(f"| {c} | {len(sub)} | {len(bad)} | {reasons} | {_fmt(sub['wall_time'].mean())} |")
        lines += ["", "## Indicators (runs that did not fail)", "",
                  "| indicator | controller | n | mean | std | p5 | p50 | p95 |", "|---|---|---|---|---|---|---|---|"]
        for _, r in stats.sort_values(["indicator", "controller"], kind="stable").iterrows():
            lines.append(f"| {_label(r.indicator)} | {r.controller} | {r.n} | {_fmt(r['mean'])} | {_fmt(r['std'])} | "
                         f"{_fmt(r.p5)} | {_fmt(r.p50)} | {_fmt(r.p95)} |")
        if len(paired):
            lines += ["", f"## Paired differences (same sample, minus {spec.controllers[0]})", "",
                      "| indicator | controller | n pairs | mean difference | std error |", "|---|---|---|---|---|"]
            for _, r in paired.iterrows():
                lines.append(f"| {_label(r.indicator)} | {r.controller} | {r.n} | {_fmt(r.mean_diff)} | "
                             f"{_fmt(r.stderr)} |")
        bad = table[table["failed"].astype(bool)]
        if len(bad):
            lines += ["", f"## Failed runs ({len(bad)}; first 20)", "", "| run | reason | message |", "|---|---|---|"]
            for _, r in bad.head(20).iterrows():
                msg = str(r.message).replace("|", "\\|").replace("\n", " ")[:200]
                lines.append(f"| {r.run_id} | {r.end_reason} | {msg} |")
    if figures:
        lines += ["", "## Figures", ""] + [f"- [{p.name}](plots/{p.name})" for p in figures]
    lines += ["", "Tables: `results.parquet` (one row per run), `summary.csv`, `paired.csv`.", ""]
    atomic_write_text(out / "summary.md", "\n".join(lines))


def _args(v) -> str:
    args = _plain(list(v.args))
    return str(args[0] if v.kind in ("values", "choice", "scale_values") else args)
