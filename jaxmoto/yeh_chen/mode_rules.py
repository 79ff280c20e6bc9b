"""The rules that name the Yeh & Chen modes at one speed (NumPy, host side): the model's
``mode_names`` (:class:`jaxmoto.LinearModel`) and :func:`jaxmoto.yeh_chen.modes.mode_names`.

A module of its own so that the model (:mod:`jaxmoto.yeh_chen.model`) can declare it without
importing the survey machinery that :mod:`jaxmoto.yeh_chen.modes` uses.
"""

from __future__ import annotations

import numpy as np

__all__ = ["name_modes"]


def name_modes(lam, vectors, U, control):
    """The rules of :func:`jaxmoto.yeh_chen.modes.mode_names` for one speed:
    a list of n names (the model protocol's ``mode_names``, :class:`jaxmoto.LinearModel`).

    Parameters
    ----------
    lam : (n,) complex array
        Eigenvalues (1/s) of the state matrix, any order.
    vectors : (n, n) complex array
        Their eigenvectors as columns, on the states :data:`jaxmoto.yeh_chen.STATES` [control].
    U : float
        Forward speed, m/s.
    control : {"fixed", "free"}
        Steering control.
    """
    lam = np.asarray(lam)
    scale = max(1.0, float(np.abs(lam).max()))
    names = [""] * len(lam)
    has_capsize = False
    for i in np.argsort(-lam.real, kind="stable"):  # capsize: the real root with the largest real part
        vec = np.abs(np.asarray(vectors)[:, i])
        complex_ = abs(lam[i].imag) > 1e-8 * scale
        phi = vec[2]
        if control == "free":
            delta = vec[4]
            if complex_:
                names[i] = "wobble" if delta > 3 * phi and abs(lam[i].imag) > 2 * np.pi else "weave"
            elif phi > delta and not has_capsize:
                names[i], has_capsize = "capsize", True
            else:
                names[i] = "other real"
        elif complex_:
            names[i] = "roll-yaw oscillation"
        else:
            names[i] = "roll" if phi > 3 * vec[0] / U else "yaw/sideslip"
    return names
