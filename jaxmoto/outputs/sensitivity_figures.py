"""Matplotlib figure of Sobol indices (:func:`jaxmoto.sobol_indices`): first-order ``S1`` and total
``ST`` per parameter, with their bootstrap confidence intervals, in the colours of
:mod:`jaxmoto.outputs.palette`.  Plotting only: returns a
:class:`matplotlib.figure.Figure` without touching global matplotlib state.  Imported lazily:
``import jaxmoto`` does not import matplotlib.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .sobol import SobolIndices

import numpy as np
from matplotlib.figure import Figure

from .palette import SOBOL_COLOURS

__all__ = ["plot_sobol_indices"]


def plot_sobol_indices(indices: SobolIndices, *, title: str | None = None, max_parameters: int = 40) -> Figure:
    """Grouped bars of ``S1`` and ``ST`` per parameter, sorted by ``ST`` (largest on the left), with
    error bars of the ``S1_conf`` / ``ST_conf`` half-widths.

    Parameters
    ----------
    indices : SobolIndices
        From :func:`jaxmoto.sobol_indices` (or :func:`jaxmoto.outputs.sobol.read_sobol_indices`).
    title : str, optional
        Figure title (default: the quantity, base samples and confidence level).
    max_parameters : int
        Show at most this many parameters, those of largest ``ST``.
    """
    names = indices.by_total()[:max_parameters]
    x = np.arange(len(names))
    fig = Figure(figsize=(max(5.0, 0.45 * len(names) + 2.0), 4.0), layout="constrained")
    ax = fig.add_subplot()
    w = 0.4
    for shift, key in ((-w / 2, "S1"), (w / 2, "ST")):
        values = [indices[n][key] for n in names]
        errors = [indices[n][f"{key}_conf"] for n in names]
        label = "first order S1" if key == "S1" else "total ST"
        ax.bar(x + shift, values, w, yerr=errors, capsize=2, color=SOBOL_COLOURS[key], label=label,
               error_kw={"elinewidth": 0.8})  # fmt: skip
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.set_xticks(x, names, rotation=60 if len(names) > 8 else 0, ha="right" if len(names) > 8 else "center")
    ax.set_ylabel("Sobol index (share of variance)")
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.legend(frameon=False)
    dropped = f", {indices.n_base_dropped} dropped (NaN)" if indices.n_base_dropped else ""
    ax.set_title(title or f"Sobol indices of {indices.quantity}\nN = {indices.n_base} base samples{dropped}, "
                 f"{100 * indices.conf_level:g} % bootstrap intervals", fontsize=10)  # fmt: skip
    return fig
