"""Paper-style figures of a :class:`quad_env.simulate.FlightLog` (the layout of the paper's Figs 5-15).

``plot_flight(log)`` draws one flight on one page: positions and yaw against their references,
roll and pitch against the desired angles of Eq. 7, the tracking errors, the control inputs
U1..U4 (commanded and after the rotor lag of Eq. 8) and the 3D path.  ``plot_comparison(logs)``
puts several controllers flown on the same scenario side by side.

Both return a :class:`matplotlib.figure.Figure` built without pyplot (no global figure state; a
figure is freed when it is no longer referenced) and save a PNG when given ``path``.  Angles are
drawn in degrees; the disturbance window and a divergence are marked on every time axis.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from quad_env.simulate import FlightLog

FIGSIZE = (16.0, 11.0)  # inches
DPI = 110
ACTUAL = "#1f4e9c"  # the flown vehicle
REFERENCE = "#d62728"  # references and desired values
APPLIED = "#ff7f0e"  # U after the rotor lag
DISTURBANCE = "#9467bd"
DIVERGED = "#000000"
#: the position-error curves: colour, line style, marker and draw order (the solid, wider e_x
#: below the dashed e_y below the dotted e_z, each with its own marker, so that curves that
#: coincide, as e_x and e_y do in the disturbed ellipse, all stay visible)
ERROR_STYLES = {
    "x": {"color": "#1f77b4", "ls": "-", "marker": "o", "lw": 2.2, "zorder": 2},
    "y": {"color": "#2ca02c", "ls": (0, (4, 2)), "marker": "s", "lw": 1.3, "zorder": 3},
    "z": {"color": "#d62728", "ls": (0, (1, 1.5)), "marker": "^", "lw": 1.3, "zorder": 4},
}
MIN_SPAN_3D = 0.5  # m: the smallest range of a 3D axis (a flat flight is not blown up to micrometres)
U_UNITS = ("N", "N", "N", "N m")  # U1 thrust, U2 and U3 force differences (b1 = l/Ix), U4 yaw torque


def _new_figure(figsize=FIGSIZE, dpi=DPI) -> Figure:
    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path) -> None:
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=fig.dpi)


def _view_end(log: FlightLog) -> float:
    """End of the time axes: the whole flight, or shortly after a divergence (the rest is NaN)."""
    if log.diverged_at is None:
        return float(log.t[-1])
    return float(min(log.t[-1], log.diverged_at + max(1.0, 0.25 * log.diverged_at)))


def disturbance_spans(log: FlightLog) -> list[tuple[float, float]]:
    """The separate spans of the flight where its disturbance acts, clipped to the flight (a gust
    centred at 0.5 s acts from t = 0, not from -1 s); a log without ``disturbance_windows`` gives
    its single ``disturbance_window``."""
    windows = log.disturbance_windows or ((log.disturbance_window,) if log.disturbance_window is not None else ())
    t0, t1 = float(log.t[0]), float(log.t[-1])
    return [(max(lo, t0), min(hi, t1)) for lo, hi in windows if lo < t1 and hi > t0]


def _seconds(t: float) -> str:
    return f"{t:.1f}".removesuffix(".0")


def disturbance_label(log: FlightLog, most: int = 3) -> str | None:
    """``"27-33 s"``, ``"0-2.1, 4-6.5 s"``, ``"1-2, 3-4, 5-6 s (+2 more)"``; None without a disturbance."""
    spans = disturbance_spans(log)
    if not spans:
        return None
    text = ", ".join(f"{_seconds(lo)}-{_seconds(hi)}" for lo, hi in spans[:most]) + " s"
    return text + (f" (+{len(spans) - most} more)" if len(spans) > most else "")


def _mark_time_axis(ax, log: FlightLog, t_end: float | None = None) -> None:
    """Shade the disturbance's spans and mark the divergence time on a time axis."""
    for lo, hi in disturbance_spans(log):
        ax.axvspan(lo, hi, color=DISTURBANCE, alpha=0.13, lw=0, zorder=0)
    if log.diverged_at is not None:
        ax.axvline(log.diverged_at, color=DIVERGED, ls="--", lw=1.2, zorder=5)
    ax.set_xlim(log.t[0], log.t[-1] if t_end is None else t_end)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.tick_params(labelsize=8)


def _finite_limits(ax, *arrays, pad: float = 0.08, top_pad: float | None = None, min_span: float = 1e-3) -> None:
    """y-limits from the finite values only (a NaN tail after a divergence must not break them);
    ``top_pad`` (a fraction of the span) leaves room for a legend."""
    vals = np.concatenate([np.asarray(a, dtype=float).ravel() for a in arrays])
    vals = vals[np.isfinite(vals)]
    if not len(vals):
        return
    lo, hi = float(vals.min()), float(vals.max())
    span = max(hi - lo, min_span)
    mid = 0.5 * (lo + hi)
    lo, hi = min(lo, mid - span / 2), max(hi, mid + span / 2)
    ax.set_ylim(lo - pad * span, hi + (pad if top_pad is None else top_pad) * span)


def _limits_3d(ax3, points: np.ndarray, min_span: float = MIN_SPAN_3D, pad: float = 0.05) -> None:
    """Each 3D axis spans the finite ``points`` (n, 3) plus ``pad``, and at least ``min_span`` (m)."""
    pts = points[np.isfinite(points).all(axis=1)]
    if not len(pts):
        return
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid = (lo + hi) / 2
    half = np.maximum((hi - lo) * (0.5 + pad), min_span / 2)
    ax3.set_xlim(mid[0] - half[0], mid[0] + half[0])
    ax3.set_ylim(mid[1] - half[1], mid[1] + half[1])
    ax3.set_zlim(mid[2] - half[2], mid[2] + half[2])


def _metric(log: FlightLog, key: str) -> float:
    v = log.metrics.get(key)
    return math.nan if v is None else float(v)


def _metrics_text(log: FlightLog) -> str:
    m = log.metrics
    lines = [
        "RMSE",
        f"  x    {_metric(log, 'rmse_x'):8.3f} m",
        f"  y    {_metric(log, 'rmse_y'):8.3f} m",
        f"  z    {_metric(log, 'rmse_z'):8.3f} m",
        f"  pos  {_metric(log, 'rmse_position'):8.3f} m",
        f"  psi  {math.degrees(_metric(log, 'rmse_psi')):8.2f} deg",
        f"max |e_pos|  {_metric(log, 'max_position_error'):6.3f} m",
        f"max tilt     {_metric(log, 'max_tilt_deg'):6.2f} deg",
    ]
    settling = [m[f"settling_time_{a}"] for a in ("x", "y", "z", "psi") if f"settling_time_{a}" in m]
    if settling:
        worst = max(settling, key=lambda v: math.inf if v is None or not math.isfinite(v) else v)
        text = "not settled" if worst is None or not math.isfinite(worst) else f"{worst:.2f} s"
        lines.append(f"settling     {text} (2 % band, slowest axis)")
    label = disturbance_label(log)
    if label is not None:
        lines.append(f"disturbance  {label}")
    lines.append("diverged     " + ("no" if log.diverged_at is None else f"at t = {log.diverged_at:.2f} s"))
    if log.diverged_at is not None:
        lines.append(f"(time axes end at {_view_end(log):.2f} s of {log.t[-1]:.0f} s)")
    return "\n".join(lines)


def _best_view(points: np.ndarray, default=(30.0, -60.0)) -> tuple[float, float]:
    """(elev, azim) in degrees from which the path looks largest (so a planar ellipse is not
    seen edge-on): the oblique view maximising the area of the projected spread of ``points``
    (n, 3) in the axes' normalised box coordinates; matplotlib's default unless another is 20 %
    better."""
    pts = points[np.isfinite(points).all(axis=1)]
    if len(pts) < 3:
        return default
    span = np.ptp(pts, axis=0)
    norm = (pts - pts.mean(axis=0)) / np.where(span > 1e-9, span, 1.0) * np.array([4.0, 4.0, 3.0])  # mplot3d box (4, 4, 3)
    cov = np.cov(norm.T)

    def area(elev: float, azim: float) -> float:
        e, a = np.radians(elev), np.radians(azim)
        u = np.array([-np.sin(a), np.cos(a), 0.0])
        v = np.array([-np.sin(e) * np.cos(a), -np.sin(e) * np.sin(a), np.cos(e)])
        basis = np.stack([u, v])
        return float(np.linalg.det(basis @ cov @ basis.T))

    # oblique views only (azimuth 30-60 deg off every axis): a view along an axis flattens the box
    azimuths = [q + d for q in (-180.0, -90.0, 0.0, 90.0) for d in (30.0, 45.0, 60.0)]
    best = max(((e, a) for e in (20.0, 30.0) for a in azimuths), key=lambda ea: area(*ea))
    return best if area(*best) > 1.2 * area(*default) else default


def _is_setpoint(reference: np.ndarray) -> bool:
    """A constant position reference: its 3D path is one point, drawn as a marker."""
    return bool(np.ptp(reference[:, :3], axis=0).max() <= 1e-9)


def _legend_handles(log: FlightLog, base: list) -> list:
    handles = list(base)
    if disturbance_spans(log):
        handles.append(Patch(color=DISTURBANCE, alpha=0.25, label="disturbance window"))
    if log.diverged_at is not None:
        handles.append(Line2D([], [], color=DIVERGED, ls="--", lw=1.2, label=f"diverged (t = {log.diverged_at:.2f} s)"))
    return handles


def plot_flight(log: FlightLog, path=None, title: str | None = None) -> Figure:
    """One flight on one page (the paper's Figs 5-15).

    Rows: (1) x, y, z (m) and psi (deg) against the reference; (2) phi and theta against the
    desired angles phi_d, theta_d of Eq. 7, then the tracking errors x, y, z (m) and psi (deg);
    (3) the control inputs U1..U4, commanded (steps) and applied after the rotor lag.  Right:
    the 3D path against the reference path and a box of metrics.  Saves a PNG at ``path`` if given.
    """
    fig = _new_figure()
    gs = fig.add_gridspec(3, 5, width_ratios=[1, 1, 1, 1, 1.8], left=0.045, right=0.945, bottom=0.065, top=0.885,
                          wspace=0.32, hspace=0.42)
    t_end = _view_end(log)
    n = int(np.searchsorted(log.t, t_end, side="right"))  # samples on the time axes
    t = log.t
    tu = t[:-1]
    st = log.state
    ref = log.reference

    # (1) positions and yaw against the reference
    for j, (name, col, unit) in enumerate((("x", 6, "m"), ("y", 8, "m"), ("z", 10, "m"), ("ψ", 4, "deg"))):
        ax = fig.add_subplot(gs[0, j])
        y, r = st[:, col], ref[:, j]  # reference columns: x_d, y_d, z_d, psi_d
        if unit == "deg":
            y, r = np.degrees(y), np.degrees(r)
        ax.plot(t, r, color=REFERENCE, ls="--", lw=1.3)
        ax.plot(t, y, color=ACTUAL, lw=1.3)
        _finite_limits(ax, y[:n], r[:n])
        ax.set_title(f"{name} ({unit})", fontsize=10)
        _mark_time_axis(ax, log, t_end)

    # (2) roll and pitch against the desired angles of Eq. 7
    for j, (name, col) in enumerate((("φ", 0), ("θ", 2))):
        ax = fig.add_subplot(gs[1, j])
        y = np.degrees(st[:, col])
        d = np.degrees(log.desired_angles[:, j])
        ax.plot(tu, d, color=REFERENCE, ls="--", lw=1.1)
        ax.plot(t, y, color=ACTUAL, lw=1.2)
        _finite_limits(ax, y[:n], d[:n])
        ax.set_title(f"{name} (deg) vs desired {name}$_d$", fontsize=10)
        _mark_time_axis(ax, log, t_end)

    # (3) tracking errors e = X_d - X
    e = log.errors
    ax = fig.add_subplot(gs[1, 2])
    marks = max(1, n // 10)  # about ten markers per curve, staggered so they do not sit on each other
    for i, name in enumerate("xyz"):
        ax.plot(t, e[:, i], label=f"e$_{name}$", markevery=(i * marks // 3, marks), markersize=4, markerfacecolor="none",
                **ERROR_STYLES[name])
    ax.axhline(0, color="0.3", lw=0.6)
    _finite_limits(ax, e[:n, :3], top_pad=0.3)
    ax.set_title("position errors (m)", fontsize=10)
    ax.legend(fontsize=8, loc="upper right", ncol=3, framealpha=0.8, handlelength=1.2, columnspacing=0.8)
    _mark_time_axis(ax, log, t_end)
    ax = fig.add_subplot(gs[1, 3])
    epsi = np.degrees(e[:, 3])
    ax.plot(t, epsi, color=ACTUAL, lw=1.1)
    ax.axhline(0, color="0.3", lw=0.6)
    _finite_limits(ax, epsi[:n])
    ax.set_title("yaw error e$_ψ$ (deg)", fontsize=10)
    _mark_time_axis(ax, log, t_end)

    # (4) control inputs: the command is held over each step (steps-post), the applied U is continuous
    for j in range(4):
        ax = fig.add_subplot(gs[2, j])
        ax.plot(tu, log.U[:, j], color=ACTUAL, lw=0.9, drawstyle="steps-post")
        ax.plot(t, log.U_applied[:, j], color=APPLIED, lw=1.2)
        _finite_limits(ax, log.U[:n, j], log.U_applied[:n, j])
        ax.set_title(f"U{j + 1} ({U_UNITS[j]})", fontsize=10)
        ax.set_xlabel("t (s)", fontsize=9)
        _mark_time_axis(ax, log, t_end)

    # (5) the 3D path (drawn in call order, so the markers stay on top of the lines)
    ax3 = fig.add_subplot(gs[0:2, 4], projection="3d", computed_zorder=False)
    ok = np.isfinite(st[:, [6, 8, 10]]).all(axis=1)
    setpoint = _is_setpoint(ref)
    if not setpoint:
        ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], color=REFERENCE, ls="--", lw=1.3, label="reference")
    ax3.plot(st[:, 6], st[:, 8], st[:, 10], color=ACTUAL, lw=1.4, label="flown")
    spans = disturbance_spans(log)
    if spans:
        win = np.zeros(len(t), dtype=bool)
        for lo, hi in spans:
            win |= (t >= lo) & (t <= hi)
        win &= ok
        if win.any():
            ax3.plot(st[win, 6], st[win, 8], st[win, 10], color=DISTURBANCE, lw=2.6, label="flown during disturbance")
    if ok.any():
        first, last = st[ok][0], st[ok][-1]
        ax3.scatter([first[6]], [first[8]], [first[10]], color="green", s=30, depthshade=False, label="start")
        ax3.scatter([last[6]], [last[8]], [last[10]], facecolors="none", edgecolors=ACTUAL, marker="s", s=60, lw=1.3,
                    depthshade=False, label="diverged here" if log.diverged else "end")
    if setpoint:  # the reference path is one point
        ax3.scatter([ref[0, 0]], [ref[0, 1]], [ref[0, 2]], color=REFERENCE, marker="x", s=50, lw=2, depthshade=False,
                    label="set-point")
    ax3.set_xlabel("x (m)", fontsize=9, labelpad=1)
    ax3.set_ylabel("y (m)", fontsize=9, labelpad=1)
    ax3.set_zlabel("z (m)", fontsize=9, labelpad=1)
    ax3.tick_params(labelsize=8, pad=0)
    ax3.view_init(*_best_view(np.vstack([st[ok][:, [6, 8, 10]], ref[:, :3]])))
    _limits_3d(ax3, np.vstack([st[:, [6, 8, 10]], ref[:, :3]]))
    ax3.set_box_aspect(None, zoom=1.1)
    ax3.set_title("3D path", fontsize=10, pad=0)

    # below the 3D path: its legend, then the metrics box
    axm = fig.add_subplot(gs[2, 4])
    axm.axis("off")
    handles, labels = ax3.get_legend_handles_labels()
    axm.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 1.3), ncol=3, fontsize=8, title="3D path",
               title_fontsize=8, framealpha=0.8)
    axm.text(0.5, 0.0, _metrics_text(log), transform=axm.transAxes, va="bottom", ha="center", multialignment="left",
             family="monospace", fontsize=9, bbox={"boxstyle": "round,pad=0.5", "facecolor": "#f6f6f6", "edgecolor": "0.6"})

    base = [Line2D([], [], color=ACTUAL, lw=1.3, label="flown / U commanded"),
            Line2D([], [], color=REFERENCE, ls="--", lw=1.3, label="reference / desired"),
            Line2D([], [], color=APPLIED, lw=1.3, label="U applied (after rotor lag)")]
    fig.legend(handles=_legend_handles(log, base), loc="upper center", bbox_to_anchor=(0.5, 0.945), ncol=6, fontsize=9,
               frameon=False)
    fig.suptitle(title or f"{log.scenario}: {log.controller}", fontsize=14, y=0.985)
    _save(fig, path)
    return fig


def _error_norm(log: FlightLog) -> np.ndarray:
    return np.linalg.norm(log.errors[:, :3], axis=1)


def plot_comparison(logs: Mapping[str, FlightLog], path=None, title: str | None = None) -> Figure:
    """Several controllers on the same scenario: position error norm vs time (linear and log
    scale) and the 3D paths, one colour per controller.  ``logs`` maps a label to its log."""
    if not logs:
        raise ValueError("plot_comparison needs at least one FlightLog, got none")
    scenarios = {lg.scenario for lg in logs.values()}
    fig = _new_figure(figsize=(16.0, 8.0))
    gs = fig.add_gridspec(2, 2, width_ratios=[1.25, 1], left=0.06, right=0.95, bottom=0.08, top=0.85, hspace=0.3, wspace=0.12)
    ax_lin = fig.add_subplot(gs[0, 0])
    ax_log = fig.add_subplot(gs[1, 0], sharex=ax_lin)
    ax3 = fig.add_subplot(gs[:, 1], projection="3d", computed_zorder=False)
    palette = [f"C{i}" for i in range(10)]
    first = next(iter(logs.values()))
    ref = first.reference
    if not _is_setpoint(ref):
        ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], color="0.35", ls="--", lw=1.3)
    handles = []
    for i, (label, lg) in enumerate(logs.items()):
        c = palette[i % len(palette)]
        en = _error_norm(lg)
        rmse = _metric(lg, "rmse_position")
        text = f"{label} (RMSE {rmse:.3f} m" + (f", diverged at {lg.diverged_at:.2f} s)" if lg.diverged else ")")
        ax_lin.plot(lg.t, en, color=c, lw=1.3)
        ax_log.semilogy(lg.t, np.where(en > 0, en, np.nan), color=c, lw=1.3)
        ax3.plot(lg.state[:, 6], lg.state[:, 8], lg.state[:, 10], color=c, lw=1.3)
        handles.append(Line2D([], [], color=c, lw=2, label=text))
        for ax in (ax_lin, ax_log):
            if lg.diverged_at is not None:
                ax.axvline(lg.diverged_at, color=c, ls="--", lw=1.0)
    for ax in (ax_lin, ax_log):
        _mark_time_axis(ax, first)
    paths = np.vstack([first.reference[:, :3]] + [lg.state[:, [6, 8, 10]] for lg in logs.values()])
    ax3.view_init(*_best_view(paths))
    _limits_3d(ax3, paths)
    norms = np.concatenate([_error_norm(lg) for lg in logs.values()])
    _finite_limits(ax_lin, norms)
    ax_lin.set_ylim(bottom=0)
    positive = norms[np.isfinite(norms) & (norms > 0)]
    if len(positive):  # at most six decades: below that the error is numerically zero
        ax_log.set_ylim(max(positive.min(), positive.max() * 1e-6) / 1.5, positive.max() * 1.5)
    x0 = first.state[0]
    ax3.scatter([x0[6]], [x0[8]], [x0[10]], color="green", s=30, depthshade=False)
    if _is_setpoint(ref):
        ax3.scatter([ref[0, 0]], [ref[0, 1]], [ref[0, 2]], color="0.2", marker="x", s=50, lw=2, depthshade=False)
    ax_lin.set_ylabel("$\\|e_{pos}\\|$ (m)", fontsize=10)
    ax_log.set_ylabel("$\\|e_{pos}\\|$ (m, log scale)", fontsize=10)
    ax_log.set_xlabel("t (s)", fontsize=10)
    ax_lin.set_title("position error norm $\\|(x_d, y_d, z_d) - (x, y, z)\\|$", fontsize=11)
    ax3.set_xlabel("x (m)", fontsize=9)
    ax3.set_ylabel("y (m)", fontsize=9)
    ax3.set_zlabel("z (m)", fontsize=9)
    ax3.tick_params(labelsize=8)
    ax3.set_title("3D paths", fontsize=11)
    if _is_setpoint(ref):
        handles.append(Line2D([], [], color="0.2", marker="x", ls="none", markersize=7, mew=2, label="set-point"))
    else:
        handles.append(Line2D([], [], color="0.35", ls="--", lw=1.3, label="reference"))
    handles.append(Line2D([], [], color="green", marker="o", ls="none", markersize=6, label="start"))
    if disturbance_spans(first):
        handles.append(Patch(color=DISTURBANCE, alpha=0.25, label="disturbance window"))
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.955), ncol=min(len(handles), 4), fontsize=9,
               frameon=False)
    fig.suptitle(title or f"{' / '.join(sorted(scenarios))}: {', '.join(logs)}", fontsize=14, y=0.99)
    _save(fig, path)
    return fig


__all__ = ["plot_comparison", "plot_flight"]


def plot_scoreboard(changes: Mapping[str, Mapping[str, tuple[float, float, float]]], path=None,
                    title: str | None = None) -> Figure:
    """Horizontal bars: per controller, the change of its mean score against a baseline, in
    percent, with its interval, one panel per set.  ``changes[set][controller] = (change, low,
    high)``.  Bars are clipped at +200 % (the clipped value is printed beside the bar)."""
    sets = list(changes)
    fig = _new_figure(figsize=(4.2 * len(sets), 0.45 * max(len(v) for v in changes.values()) + 1.4), dpi=80)
    for k, name in enumerate(sets):
        ax = fig.add_subplot(1, len(sets), k + 1)
        items = list(changes[name].items())[::-1]
        y = np.arange(len(items))
        vals = np.array([v[0] for _, v in items])
        shown = np.clip(vals, -100.0, 200.0)
        err = np.array([[max(v[0] - v[1], 0.0), max(v[2] - v[0], 0.0)] for _, v in items]).T
        colours = ["#2ca02c" if v < 0 else "#d62728" for v in vals]
        ax.barh(y, shown, color=colours, alpha=0.8)
        ax.errorbar(np.clip(vals, -100.0, 200.0), y, xerr=np.where(vals > 200.0, 0.0, err), fmt="none", ecolor="k", lw=1)
        for yi, v, s in zip(y, vals, shown):
            ax.text(max(s, 0.0) + 4, yi, f"{v:+.0f} %", va="center", ha="left", fontsize=8)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_yticks(y, [c for c, _ in items] if k == 0 else [""] * len(items))
        ax.set_xlim(-110.0, 230.0)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("score vs paper FLC (%)")
        ax.grid(axis="x", alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    _save(fig, path)
    return fig
