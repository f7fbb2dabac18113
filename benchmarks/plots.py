"""Paper-style figures from a saved results folder (``radareye plot DIR``), nothing re-run.

Reads ``DIR/summary.json`` and ``DIR/trials/*.npz`` (written by :func:`benchmarks.runner.run_suite`) and
writes PNG and PDF versions into ``DIR/figures/`` sized for a paper column (3.5 in wide, 8 pt text):

- ``fig2_spectra``: AoA-ToF spectrum of a static frame (after the pour, else the first) next to one during
  pouring, each in dB re. its own maximum (paper Fig. 2);
- ``fig3_evolution``: range-time evolution of the spectrum (max over angle) during a pour with the peak
  tracker's and the physics tracker's tracks and the truth over it (paper Fig. 3);
- ``fig5_static``: estimate vs truth for incremental (static) filling, every tracker (paper Fig. 5);
- ``fig6a_pour_curves``: level vs time of every tracker against the truth for one pour (paper Fig. 6);
- ``fig6b_errors``: distribution (CDF) of the absolute error during the pours, every tracker;
- ``fig6c_latency``: per-update processing time of every tracker (median, p5-p95);
- ``sweep_GROUP``: median error (and p95) against the swept value, one figure per sweep group.

A figure whose data is not in the folder (no static group, no saved spectra, ...) is skipped with a note;
matplotlib (Agg) is imported only here, inside :func:`plot_results`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.runner import BenchError, load_results, load_trial, ok_trials

COLUMN_WIDTH_IN = 3.5
TRACKER_COLORS = {
    "physics": "#1b6ca8",
    "physics-paper": "#6baed6",
    "peak": "#d95f02",
    "smooth": "#7570b3",
    "kalman": "#1b9e77",
    "learned": "#e7298a",
}
_FALLBACK = ("#66a61e", "#e6ab02", "#a6761d", "#666666")


def tracker_color(name: str, names: Sequence[str] = ()) -> str:
    """A stable colour per tracker name."""
    if name in TRACKER_COLORS:
        return TRACKER_COLORS[name]
    others = [n for n in names if n not in TRACKER_COLORS]
    i = others.index(name) if name in others else abs(hash(name))
    return _FALLBACK[i % len(_FALLBACK)]


def _setup() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    plt.rcParams.update(
        {
            "font.size": 8,
            "axes.labelsize": 8,
            "axes.titlesize": 8,
            "legend.fontsize": 7,
            "xtick.labelsize": 7,
            "ytick.labelsize": 7,
            "lines.linewidth": 1.0,
            "axes.linewidth": 0.6,
            "savefig.dpi": 300,
            "figure.dpi": 100,
            "pdf.fonttype": 42,
        }
    )
    return plt


def plot_results(results_dir: str | Path, out_dir: str | Path | None = None, dpi: int = 300) -> list[Path]:
    """Write every figure the folder has data for; returns the files written (PNG at ``dpi`` and PDF).

    Raises :class:`benchmarks.runner.BenchError` when the folder is not a results folder.
    """
    res = Path(results_dir)
    summary, _rows = load_results(res)
    out = Path(out_dir) if out_dir is not None else res / "figures"
    out.mkdir(parents=True, exist_ok=True)
    plt = _setup()
    written: list[Path] = []
    notes: list[str] = []
    for fn in (_fig2, _fig3, _fig5, _fig6a, _fig6b, _fig6c, _sweeps):
        try:
            made = fn(plt, res, summary)
        except _Skip as skip:
            notes.append(f"{fn.__name__.lstrip('_')}: {skip}")
            continue
        for name, fig in made:
            fig.canvas.draw()  # lay out once; then freeze it so that the PDF gets exactly the PNG's layout
            fig.set_layout_engine("none")
            for ext in ("png", "pdf"):
                p = out / f"{name}.{ext}"
                fig.savefig(p, bbox_inches="tight", dpi=dpi)
                written.append(p)
            plt.close(fig)
    (out / "README.txt").write_text(
        "Figures regenerated from "
        + str(res)
        + " by `radareye plot`.\n"
        + ("Skipped:\n" + "\n".join(f"- {n}" for n in notes) + "\n" if notes else "")
    )
    return written


def _legend_above(ax: Any, title: str, ncol: int = 3, **kw: Any) -> None:
    """Legend in rows above the axes, as wide as the axes, and the title above the figure."""
    ax.legend(
        ncol=ncol,
        loc="lower left",
        bbox_to_anchor=(0.0, 1.02, 1.0, 0.1),
        mode="expand",
        frameon=False,
        borderaxespad=0.0,
        handlelength=1.5,
        **kw,
    )
    ax.figure.suptitle(title, fontsize=8)


class _Skip(Exception):
    """A figure without data in this results folder."""


def _trials_with(res: Path, summary: dict, role: str, key: str | None = None) -> list[tuple[dict, dict]]:
    out = []
    for t in ok_trials(summary, role=role):
        try:
            d = load_trial(res, t["trial_id"])
        except BenchError:
            continue
        if key is None or key in d:
            out.append((t, d))
    return out


def _tracker_index(d: dict, name: str) -> int | None:
    names = [str(x) for x in d["trackers"]]
    return names.index(name) if name in names else None


# ---- Fig. 2 ----------------------------------------------------------------------------------------------


def _fig2(plt: Any, res: Path, summary: dict) -> list:
    trials = _trials_with(res, summary, "pour", "spectra")
    if not trials:
        raise _Skip("no pour trial with saved spectra (save_spectra = true in the suite)")
    t, d = trials[0]
    ang_deg = np.degrees(d["grid_angles_rad"])
    rng_cm = d["grid_ranges_m"] * 100.0
    frames = d["spectrum_frames"]
    spectra = d["spectra"].astype(np.float64)
    fig, axes = plt.subplots(1, 2, figsize=(COLUMN_WIDTH_IN, 1.9), sharey=True, constrained_layout=True)
    im = None
    for ax, sp, fi, title in zip(axes, spectra, frames, ("static", "pouring"), strict=True):
        ref = max(float(sp.max()), 1e-30)
        db = 20.0 * np.log10(np.maximum(sp, ref * 1e-4) / ref)
        im = ax.pcolormesh(ang_deg, rng_cm, db.T, shading="nearest", cmap="viridis", vmin=-30, vmax=0)
        truth_r = (float(d["radar_height_m"]) - d["truth_level_cm"][fi] / 100.0) * 100.0
        ax.axhline(truth_r, color="w", ls="--", lw=0.7)
        ax.set_title(f"{title}, t = {d['time_s'][fi]:.1f} s")
    fig.supxlabel("angle from boresight [deg]", fontsize=8)
    axes[0].set_ylabel("one-way range [cm]")
    axes[0].invert_yaxis()
    cb = fig.colorbar(im, ax=axes, shrink=0.9, pad=0.02)
    cb.set_label("power re. its max [dB]")
    fig.text(0.01, -0.04, f"{t['trial_id']} ({t['scenario']}); dashed: true surface range", fontsize=6)
    return [("fig2_spectra", fig)]


# ---- Fig. 3 ----------------------------------------------------------------------------------------------


def _fig3(plt: Any, res: Path, summary: dict) -> list:
    trials = _trials_with(res, summary, "pour", "profile")
    if not trials:
        raise _Skip("no pour trial with saved range profiles")
    t, d = trials[0]
    time_s = d["time_s"]
    rng_cm = d["grid_ranges_m"] * 100.0
    prof = d["profile"].astype(np.float64)
    prof_db = 20.0 * np.log10(np.maximum(prof, prof.max() * 1e-4) / prof.max(axis=1, keepdims=True))
    fig, ax = plt.subplots(figsize=(COLUMN_WIDTH_IN, 2.3), constrained_layout=True)
    im = ax.pcolormesh(time_s, rng_cm, prof_db.T, shading="nearest", cmap="magma", vmin=-30, vmax=0)
    truth_r = (float(d["radar_height_m"]) - d["truth_level_cm"] / 100.0) * 100.0
    ax.plot(time_s, truth_r, color="#00e5ff", ls="--", lw=0.9, label="truth", zorder=4)
    for name, style in (("peak", dict(ls="none", marker=".", ms=1.5)), ("physics", dict(ls="-", lw=1.0))):
        k = _tracker_index(d, name)
        if k is None:
            continue
        ax.plot(time_s, d["est_range_m"][k] * 100.0, color=tracker_color(name), label=name, **style)
    pouring = d["pouring"]
    if pouring.any():
        ax.axvspan(time_s[pouring][0], time_s[pouring][-1], color="w", alpha=0.08, lw=0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("one-way range [cm]")
    ax.set_ylim(rng_cm[-1], rng_cm[0])
    cb = fig.colorbar(im, ax=ax, pad=0.02)
    cb.set_label("power re. frame max [dB]")
    _legend_above(ax, f"spectrum evolution, {t['scenario']} seed {t['seed']}", markerscale=4)
    return [("fig3_evolution", fig)]


# ---- Fig. 5 ----------------------------------------------------------------------------------------------


def _fig5(plt: Any, res: Path, summary: dict) -> list:
    trials = _trials_with(res, summary, "static-fill")
    if not trials:
        raise _Skip("no static-fill trials")
    names = summary.get("trackers", [])
    fig, (ax, ax2) = plt.subplots(
        2,
        1,
        figsize=(COLUMN_WIDTH_IN, 3.2),
        sharex=True,
        gridspec_kw={"height_ratios": [2, 1]},
        constrained_layout=True,
    )
    lo, hi = math.inf, -math.inf
    n_trk = max(1, len(names))
    for ki, name in enumerate(names):
        xs, ys, y_lo, y_hi = [], [], [], []
        for _t, d in trials:
            k = _tracker_index(d, name)
            if k is None:
                continue
            e = d["est_level_cm"][k]
            e = e[np.isfinite(e)]
            if not e.size:
                continue
            truth = float(np.median(d["truth_level_cm"]))
            xs.append(truth)
            ys.append(float(np.median(e)))
            y_lo.append(float(np.percentile(e, 5)))
            y_hi.append(float(np.percentile(e, 95)))
        if not xs:
            continue
        order = np.argsort(xs)
        x = np.asarray(xs)[order]
        y = np.asarray(ys)[order]
        dx = (ki - (n_trk - 1) / 2) * 0.04  # small horizontal offset so the markers do not hide each other
        err = np.vstack([y - np.asarray(y_lo)[order], np.asarray(y_hi)[order] - y])
        c = tracker_color(name, names)
        ax.errorbar(x + dx, y, yerr=err, fmt="o", ms=2.5, lw=0.7, capsize=1.5, color=c, label=name)
        ax2.plot(x + dx, np.abs(y - x) * 10.0, "o-", ms=2.5, color=c)
        lo, hi = min(lo, x.min(), y.min()), max(hi, x.max(), y.max())
    if not math.isfinite(lo):
        raise _Skip("static-fill trials have no estimates")
    pad = 0.05 * (hi - lo + 1e-9)
    ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], color="k", lw=0.6, ls=":", label="ideal")
    ax.set_ylabel("estimated level [cm]")
    _legend_above(ax, "incremental filling (static): median, 5-95 % of frames", ncol=4)
    ax2.set_yscale("log")
    ax2.set_xlabel("true level [cm]")
    ax2.set_ylabel("|median error| [mm]")
    return [("fig5_static", fig)]


# ---- Fig. 6 ----------------------------------------------------------------------------------------------


def _fig6a(plt: Any, res: Path, summary: dict) -> list:
    trials = _trials_with(res, summary, "pour")
    if not trials:
        raise _Skip("no pour trials")
    t, d = trials[0]
    names = [str(x) for x in d["trackers"]]
    fig, (ax, ax2) = plt.subplots(
        2,
        1,
        figsize=(COLUMN_WIDTH_IN, 3.2),
        sharex=True,
        gridspec_kw={"height_ratios": [2, 1]},
        constrained_layout=True,
    )
    time_s = d["time_s"]
    ax.plot(time_s, d["truth_level_cm"], color="k", lw=1.0, ls="--", label="truth", zorder=3)
    for k, name in enumerate(names):
        e = d["est_level_cm"][k]
        if not np.isfinite(e).any():
            continue
        c = tracker_color(name, names)
        ax.plot(time_s, e, color=c, lw=0.8, label=name, zorder=2)
        ax2.plot(time_s, np.abs(e - d["truth_level_cm"]), color=c, lw=0.7)
    truth = d["truth_level_cm"]
    span = truth.max() - truth.min()
    ax.set_ylim(truth.min() - 0.3 * span - 0.5, truth.max() + 0.3 * span + 0.5)
    ax.set_ylabel("level [cm]")
    _legend_above(ax, f"pouring, {t['scenario']} seed {t['seed']}", ncol=4)
    ax2.set_yscale("log")
    ax2.set_ylim(1e-3, 20)
    ax2.axhline(2.0, color="0.4", lw=0.6, ls=":")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("|error| [cm]")
    return [("fig6a_pour_curves", fig)]


def _fig6b(plt: Any, res: Path, summary: dict) -> list:
    trials = _trials_with(res, summary, "pour")
    if not trials:
        raise _Skip("no pour trials")
    names = summary.get("trackers", [])
    fig, ax = plt.subplots(figsize=(COLUMN_WIDTH_IN, 2.2), constrained_layout=True)
    plotted = False
    for name in names:
        errs = []
        for _t, d in trials:
            k = _tracker_index(d, name)
            if k is not None:
                errs.append(np.abs(d["est_level_cm"][k] - d["truth_level_cm"]))
        if not errs:
            continue
        e = np.concatenate(errs)
        n_all = e.size
        e = np.sort(e[np.isfinite(e)])
        if not e.size:
            continue
        cdf = np.arange(1, e.size + 1) / n_all  # frames without an estimate never reach the top
        ax.step(np.maximum(e, 1e-4), cdf, where="post", color=tracker_color(name, names), label=name)
        plotted = True
    if not plotted:
        raise _Skip("pour trials have no estimates")
    ax.set_xscale("log")
    ax.set_xlim(1e-3, 30)
    ax.set_ylim(0, 1.0)
    ax.axvline(2.0, color="0.4", lw=0.6, ls=":")
    ax.set_xlabel("absolute level error [cm]")
    ax.set_ylabel("fraction of frames")
    ax.set_title(f"error distribution, {len(trials)} pour trial(s)")
    ax.legend(loc="upper left", frameon=False)
    return [("fig6b_errors", fig)]


def _fig6c(plt: Any, res: Path, summary: dict) -> list:
    trials = _trials_with(res, summary, "pour") or _trials_with(res, summary, "static-fill")
    if not trials:
        raise _Skip("no trials with latencies")
    names = summary.get("trackers", [])
    fig, ax = plt.subplots(figsize=(COLUMN_WIDTH_IN, 1.9), constrained_layout=True)
    labels, meds = [], []
    for i, name in enumerate(names):
        lat = []
        for _t, d in trials:
            k = _tracker_index(d, name)
            if k is not None:
                lat.append(d["latency_ms"][k])
        if not lat:
            continue
        x = np.concatenate(lat)
        x = x[np.isfinite(x)]
        if not x.size:
            continue
        med, p5, p95 = np.percentile(x, [50, 5, 95])
        ax.barh(i, med, color=tracker_color(name, names), height=0.6)
        ax.errorbar(med, i, xerr=[[med - p5], [p95 - med]], color="k", lw=0.7, capsize=2)
        ax.text(p95 * 1.15, i, f"{med:.3g} ms", va="center", fontsize=6.5)
        labels.append((i, name))
        meds.append(med)
    if not labels:
        raise _Skip("no latencies recorded")
    ax.set_yticks([i for i, _ in labels], [n for _, n in labels])
    ax.set_xscale("log")
    ax.set_xlim(min(meds) / 3, max(meds) * 20)
    ax.invert_yaxis()
    ax.set_xlabel("time per update, raw frame to level [ms]")
    ax.set_title("response time (median, 5-95 %)")
    return [("fig6c_latency", fig)]


# ---- sweeps ----------------------------------------------------------------------------------------------


def _sweeps(plt: Any, res: Path, summary: dict) -> list:
    groups = {n: g for n, g in summary.get("groups", {}).items() if g.get("role") == "sweep"}
    if not groups:
        raise _Skip("no sweep groups")
    table = summary.get("table", [])
    names = summary.get("trackers", [])
    made = []
    for gname, g in groups.items():
        rows = [r for r in table if r["group"] == gname and r["case"] != "*"]
        if not rows:
            continue
        cases: list[str] = []
        values: list[Any] = []
        for r in rows:
            if r["case"] not in cases:
                cases.append(r["case"])
                values.append(r["case_value"])
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        xpos = {c: (float(v) if numeric else i) for i, (c, v) in enumerate(zip(cases, values, strict=True))}
        fig, ax = plt.subplots(figsize=(COLUMN_WIDTH_IN, 2.2), constrained_layout=True)
        for name in names:
            pts = sorted((xpos[r["case"]], r["median_err_cm"], r["p95_err_cm"]) for r in rows if r["tracker"] == name)
            pts = [p for p in pts if p[1] is not None]
            if not pts:
                continue
            x, med, p95 = (np.asarray(v, dtype=float) for v in zip(*pts, strict=True))
            c = tracker_color(name, names)
            ax.plot(x, med, "o-", ms=3, color=c, label=name)
            ax.plot(x, p95, "v:", ms=2.5, lw=0.7, color=c)
        ax.set_yscale("log")
        if not numeric:
            ax.set_xticks(list(range(len(cases))), cases)
            ax.set_xlim(-0.5, len(cases) - 0.5)
        ax.set_xlabel(g.get("label") or g.get("param") or gname)
        ax.set_ylabel("level error [cm]")
        _legend_above(ax, f"sweep {gname}: median (solid), p95 (dotted)", ncol=4)
        made.append((f"sweep_{gname}", fig))
    if not made:
        raise _Skip("sweep groups have no successful trials")
    return made
