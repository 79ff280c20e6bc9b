"""Matplotlib figures of a survey's results (data from :func:`jaxmoto.open_survey`).

Stability-region, critical-speed and strategy maps over two parameters, class fractions and
critical-speed histograms over the designs, and the stored eigenvalues of one design.  Plotting
only, as :mod:`jaxmoto.outputs.paper_figures` (the paper's figures): each function returns a
:class:`matplotlib.figure.Figure` without touching global matplotlib state; colours come from
:mod:`jaxmoto.outputs.palette`.  Imported lazily: ``import jaxmoto`` does not import matplotlib.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..yeh_chen.closed_forms import STRATEGY_CODES
from .palette import CLASS_COLOURS, SPEED_COLORMAP, STRATEGY_COLOURS, critical_speed_colour
from .paper_figures import mark_speeds
from .schema import CLASS_CODES

#: Designs without the critical speed (none in the speed range, or invalid): a light grey, not the
#: figure's white, with a legend entry saying so.
NO_SPEED_COLOUR = "0.85"

#: The real parts of the survey's eigenvalue plot (all one colour: they are not tracked by mode).
REAL_PART_COLOUR = "tab:blue"

__all__ = [
    "plot_critical_speed_histograms",
    "plot_critical_speed_maps",
    "plot_stability_maps",
    "plot_stable_fraction",
    "plot_strategy_map",
    "plot_survey_real_parts",
]

#: Names of the codes, as in the HDF5 ``codes`` attributes.
CLASS_NAMES = CLASS_CODES
STRATEGY_NAMES = {code: name.replace("_", " ") for code, name in STRATEGY_CODES.items()}


def _grid_axes(result, x, y):
    """Unique values of two grid parameters (angles in degrees, :func:`_shown`) and the index of
    each design in the (y, x) image."""
    dx, dy = _shown(result, x), _shown(result, y)
    xs, ys = np.unique(dx), np.unique(dy)
    return xs, ys, np.searchsorted(xs, dx), np.searchsorted(ys, dy)


def _shown(result, name):
    """A parameter's values as the axes show them: angles (stored in rad) in degrees, which is
    what engineers read (rake 0.47 rad is 27 deg); everything else as stored."""
    v = np.asarray(result.designs[name])
    return np.degrees(v) if _unit(result, name) == "rad" else v


def plot_stability_maps(result, x, y, *, speeds, title=None) -> Figure:
    """Class of each control over two grid parameters at a few speeds (rows: controls).

    Parameters
    ----------
    result : SurveyResult
        A grid survey read with :func:`jaxmoto.open_survey`.
    x, y : str
        The two varied parameters (abscissa, ordinate).
    speeds : sequence of float
        Speeds (m/s) to show; the nearest stored speed is used.
    title : str, optional
        Figure title.
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap

    codes = [-2, -1, 0, 1, 2, 3]
    cmap = ListedColormap([CLASS_COLOURS[c] for c in codes])
    norm = BoundaryNorm(np.arange(-2.5, 4.0, 1.0), cmap.N)
    xs, ys, ix, iy = _grid_axes(result, x, y)
    controls = list(result.points["class"])
    fig = Figure(figsize=(3.0 * len(speeds) + 1.0, 2.8 * len(controls)), layout="constrained")
    axes = fig.subplots(len(controls), len(speeds), squeeze=False)
    grid = result.points["speed"]
    for r, c in enumerate(controls):
        for k, u in enumerate(speeds):
            j = int(np.argmin(np.abs(grid - u)))
            img = np.full((ys.size, xs.size), -2, dtype=int)
            img[iy, ix] = result.points["class"][c][:, j]
            ax = axes[r, k]
            ax.pcolormesh(xs, ys, img, cmap=cmap, norm=norm, shading="nearest")
            ax.set_title(f"{c} control, U = {grid[j]:.1f} m/s", fontsize=9)
            ax.set_xlabel(_label(result, x))
            ax.set_ylabel(_label(result, y))
    handles = [_patch(CLASS_COLOURS[c], CLASS_NAMES[c]) for c in (0, 1, 2, 3, -1)]
    fig.legend(handles=handles, loc="outside lower center", ncol=5, fontsize=8)
    fig.suptitle(title or "Stability regions")
    return fig


def plot_critical_speed_maps(result, x, y, *, title=None) -> Figure:
    """Each per-design critical speed over two grid parameters (m/s; white where none).

    Parameters
    ----------
    result : SurveyResult
        A grid survey.
    x, y : str
        The two varied parameters.
    title : str, optional
        Figure title.
    """
    import matplotlib

    xs, ys, ix, iy = _grid_axes(result, x, y)
    names = list(result.designs["critical_speed"])
    fig = Figure(figsize=(3.6 * len(names), 3.4), layout="constrained")
    axes = fig.subplots(1, len(names), squeeze=False)[0]
    cmap = matplotlib.colormaps[SPEED_COLORMAP].with_extremes(bad=NO_SPEED_COLOUR)
    missing = False
    for ax, name in zip(axes, names, strict=True):
        img = np.full((ys.size, xs.size), np.nan)
        img[iy, ix] = result.designs["critical_speed"][name]
        panel = name.replace("_", " ")
        fin = img[np.isfinite(img)]
        missing |= fin.size < img.size
        if fin.size and np.ptp(fin) <= 1e-9 * max(1.0, abs(fin[0])):
            # A uniform field: its value in the title, one colour, no colour bar pretending a range.
            ax.pcolormesh(xs, ys, np.where(np.isfinite(img), 0.5, np.nan), shading="nearest", cmap=cmap,
                          vmin=0.0, vmax=1.0)  # fmt: skip
            panel += f": {fin[0]:.4g} m/s everywhere" + (" it exists" if fin.size < img.size else "")
        else:
            m = ax.pcolormesh(xs, ys, img, shading="nearest", cmap=cmap)
            if fin.size:
                fig.colorbar(m, ax=ax, label="m/s")
        ax.set_title(panel, fontsize=9)
        ax.set_xlabel(_label(result, x))
        ax.set_ylabel(_label(result, y))
    if missing:  # say what the grey is: no boundary of that kind in the speed range, or invalid
        fig.legend(handles=[_patch(NO_SPEED_COLOUR, "none in the speed range, or an invalid design")],
                   loc="outside lower center", fontsize=8)  # fmt: skip
    fig.suptitle(title or "Critical speeds")
    return fig


def plot_strategy_map(result, x, y, *, title=None, max_points=50_000) -> Figure:
    """Strategy case (section 4.5) of each design over two parameters (grid or scattered samples).

    Parameters
    ----------
    result : SurveyResult
        A Yeh & Chen survey.
    x, y : str
        The two parameters.
    title : str, optional
        Figure title.
    max_points : int
        At most this many designs are drawn (a deterministic subsample).
    """
    case = result.designs["strategy_case"]
    n = case.size
    take = np.arange(n) if n <= max_points else np.linspace(0, n - 1, max_points).astype(int)
    fig = Figure(figsize=(6.0, 4.6), layout="constrained")
    ax = fig.subplots()
    codes = np.unique(case)
    if codes.size == 1:  # thousands of dots of one colour say less than one sentence
        ax.set_xlim(*_extent(_shown(result, x)))
        ax.set_ylim(*_extent(_shown(result, y)))
        name = STRATEGY_NAMES[int(codes[0])]
        name = f"case {name}" if name in ("A", "B", "C") else name
        ax.text(
            0.5,
            0.5,
            f"every design is {name}\n({n:,} designs)",
            ha="center",
            va="center",
            transform=ax.transAxes,
            fontsize=13,
            color=STRATEGY_COLOURS.get(int(codes[0]), "k"),
        )
        ax.set_xlabel(_label(result, x))
        ax.set_ylabel(_label(result, y))
        fig.suptitle(title or "Steering strategy case")
        return fig
    for code, colour in STRATEGY_COLOURS.items():
        sel = take[case[take] == code]
        if sel.size:
            ax.scatter(_shown(result, x)[sel], _shown(result, y)[sel], s=4, color=colour,
                       label=f"{STRATEGY_NAMES[code]} ({np.mean(case == code):.1%})")  # fmt: skip
    ax.set_xlabel(_label(result, x))
    ax.set_ylabel(_label(result, y))
    ax.legend(fontsize=7, markerscale=3, loc="best")
    fig.suptitle(title or "Steering strategy case")
    return fig


def plot_stable_fraction(result, *, title=None) -> Figure:
    """Fraction of valid designs in each class vs speed, per control.

    Parameters
    ----------
    result : SurveyResult
        Any survey.
    title : str, optional
        Figure title.
    """
    speeds = result.points["speed"]
    controls = list(result.points["class"])
    fig = Figure(figsize=(6.4, 2.8 * len(controls)), layout="constrained")
    axes = fig.subplots(len(controls), 1, sharex=True, squeeze=False)[:, 0]
    valid = result.designs["valid"] == 0
    for ax, c in zip(axes, controls, strict=True):
        cls = result.points["class"][c][valid]
        bottom = np.zeros(speeds.size)
        for code in (0, 1, 2, 3):
            frac = np.mean(cls == code, axis=0) if cls.size else bottom * 0
            ax.fill_between(speeds, bottom, bottom + frac, color=CLASS_COLOURS[code], label=CLASS_NAMES[code],
                            step="mid")  # fmt: skip
            bottom = bottom + frac
        ax.set_ylim(0, 1)
        ax.set_ylabel(f"fraction ({c})")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("SPEED (m/s)")
    fig.suptitle(title or f"Class fractions of {int(valid.sum()):,} valid designs")
    return fig


def plot_critical_speed_histograms(result, *, title=None, bins=60) -> Figure:
    """Distributions of the per-design critical speeds (designs where each exists).

    Parameters
    ----------
    result : SurveyResult
        Any survey.
    title : str, optional
        Figure title.
    bins : int
        Histogram bins over the speed range.
    """
    speeds = result.points["speed"]
    names = list(result.designs["critical_speed"])
    fig = Figure(figsize=(3.4 * len(names), 3.0), layout="constrained")
    axes = fig.subplots(1, len(names), squeeze=False)[0]
    edges = np.linspace(speeds[0], speeds[-1], bins + 1)
    for k, (ax, name) in enumerate(zip(axes, names, strict=True)):
        v = result.designs["critical_speed"][name]
        fin = v[np.isfinite(v)]
        ax.hist(fin, bins=edges, color=critical_speed_colour(name, k))
        ax.set_title(f"{name.replace('_', ' ')}: {fin.size:,}/{v.size:,} designs", fontsize=9)
        ax.set_xlabel("m/s")
    axes[0].set_ylabel("designs")
    fig.suptitle(title or "Critical speeds")
    return fig


def plot_survey_real_parts(result, *, design=0, title=None, ylim=None) -> Figure:
    """Real (and imaginary) parts of the stored eigenvalues of one design vs speed.

    Parameters
    ----------
    result : SurveyResult
        A survey stored with ``store.eigenvalues = true``.
    design : int
        Design index.
    title : str, optional
        Figure title.
    ylim : (float, float), optional
        y-limits of the real-part panel.
    """
    speeds = result.points["speed"]
    controls = list(result.points["eigenvalues"])
    fig = Figure(figsize=(6.4, 3.4 * len(controls)), layout="constrained")
    axes = fig.subplots(len(controls), 1, squeeze=False)[:, 0]
    for ax, c in zip(axes, controls, strict=True):
        lam = result.points["eigenvalues"][c][design]
        # One colour: the stored eigenvalues are sorted at each speed, not tracked along a mode, so a
        # colour per rank would swap at every crossing and suggest modes that are not there.
        re = np.sort(lam.real, axis=1)
        for k in range(re.shape[1]):
            ax.plot(speeds, re[:, k], lw=1.1, color=REAL_PART_COLOUR)
        im_ax = ax.twinx()  # |Im| on its own axis: a frequency, not a growth rate on the same scale
        im_ax.plot(speeds, np.abs(lam.imag).max(axis=1), color="0.5", ls=":", lw=1)
        im_ax.set_ylabel(r"largest |Im $\lambda$| (rad/s)", color="0.4", fontsize=8)
        im_ax.set_ylim(bottom=0)
        im_ax.tick_params(axis="y", colors="0.4", labelsize=7)
        ax.axhline(0, color="k", lw=0.8)
        if ylim:
            ax.set_ylim(*ylim)
        ax.set_xlim(speeds[0], speeds[-1])
        crit = result.designs["critical_speed"]
        # Mark this control's critical speeds (Yeh & Chen: fixed / free_*; Whipple: all).
        names = [n for n in crit if n.startswith(c)] or list(crit)
        colour = {n: critical_speed_colour(n, k) for k, n in enumerate(crit)}
        marks = [(float(crit[n][design]), f"{n} {float(crit[n][design]):.4f}", colour[n], "--") for n in names]
        mark_speeds(ax, [m for m in marks if np.isfinite(m[0])], fontsize=7)
        ax.set_ylabel(f"Re $\\lambda$, {c} control (1/s)")
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color=REAL_PART_COLOUR, lw=1.1, label="real parts (sorted at each speed, not "
                          "tracked by mode)"),
                   Line2D([], [], color="0.5", ls=":", lw=1, label="largest |Im λ| (right axis)")]  # fmt: skip
        ax.legend(handles=handles, fontsize=7, loc="lower left")
    axes[-1].set_xlabel("SPEED (m/s)")
    fig.suptitle(title or "Eigenvalues vs speed")
    return fig


def _extent(v):
    lo, hi = float(np.min(v)), float(np.max(v))
    pad = 0.02 * (hi - lo) or 0.5 * max(abs(lo), 1e-9)
    return lo - pad, hi + pad


def _patch(colour, label):
    from matplotlib.patches import Patch

    return Patch(color=colour, label=label)


def _unit(result, name):
    return {i.name: i.unit for i in _parameters(result)}.get(name, "")


def _label(result, name):
    unit = _unit(result, name)
    return f"{name} ({'deg' if unit == 'rad' else unit})"


def _parameters(result):
    from ..survey.registry import get_model

    return get_model(result.survey["model"]).parameter_info  # the survey names it resolvably
