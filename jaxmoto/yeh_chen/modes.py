"""Names of the Yeh & Chen modes, read from the eigenvectors (computation; the figures draw them).

:func:`mode_names` labels every eigenvalue of :func:`jaxmoto.state_matrix` over a speed grid as
capsize, weave, wobble (free control) or the roll-yaw oscillation, roll, yaw/sideslip (fixed
control); Figs 8 and 10 (:mod:`jaxmoto.outputs.paper_figures`) colour the real parts by it.
"""

from __future__ import annotations

import numpy as np

from .mode_rules import name_modes

__all__ = ["mode_names", "name_modes"]


def mode_names(p, speeds, control):
    """Eigenvalues of the Yeh & Chen model over ``speeds`` and the name of the mode of each.

    LAPACK (NumPy) eigenvalues and eigenvectors of :func:`jaxmoto.state_matrix`; each row sorted
    by decreasing real part.  The name comes from the eigenvector, comparing the angles
    phi (roll), delta (steer) and the sideslip v/U, all in rad:

    free control
        a complex pair is *wobble* if |delta| > 3 |phi| (steer-dominated) and its frequency is
        above 1 Hz (Table 1: up to 7.6 Hz), else *weave* (roll, yaw and steer together, up
        to about 4 Hz; steer-heavy only near 0.6 m/s, where it is slow); of the real
        eigenvalues with |phi| > |delta| the one with the largest real part is *capsize*, the
        other real ones (fast steer and tyre roots, off the chart of Fig. 10) are *other real*.
    fixed control (steer locked: no steer state)
        a complex pair is the *roll-yaw oscillation*; a real eigenvalue is *roll* if
        |phi| > 3 |v|/U, else *yaw/sideslip*.

    Parameters
    ----------
    p : jaxmoto.yeh_chen.Params
        One design.
    speeds : array of float
        Forward speeds, m/s.
    control : {"fixed", "free"}
        Steering control.

    Returns
    -------
    (lam, names) : ``(len(speeds), n)`` complex array and object array of str.
    """
    from ..core.modes import state_matrix_sweep
    from .model import YEH_CHEN

    speeds = np.asarray(speeds, dtype=float)
    A = np.asarray(state_matrix_sweep(YEH_CHEN, p, speeds, control))
    w, V = np.linalg.eig(A)
    order = np.argsort(-w.real, axis=-1, kind="stable")
    w = np.take_along_axis(w, order, axis=-1)
    V = np.take_along_axis(V, order[:, None, :], axis=-1)
    names = np.empty(w.shape, dtype=object)
    for s_, u in enumerate(speeds):
        names[s_] = name_modes(w[s_], V[s_], u, control)
    return w, names
