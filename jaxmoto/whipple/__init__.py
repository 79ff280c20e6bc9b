r"""The linearised Whipple bicycle benchmark of Meijaard, Papadopoulos, Ruina & Schwab (2007).

J. P. Meijaard, J. M. Papadopoulos, A. Ruina and A. L. Schwab, "Linearized dynamics equations
for the balance and steer of a bicycle: a benchmark and review", Proc. R. Soc. A 463 (2007)
1955-1982.  jaxmoto's survey engine uses this model as an outside check of the engine: its
coefficients, eigenvalues and critical speeds are published to 14 digits.

Conventions (the paper's, section 2 and Fig. 1): axes fixed at the rear-wheel contact P in
the upright reference configuration, x forward, y to the right, z down (so heights are
negative z).  Four rigid bodies: rear wheel R, rear body B (frame and rider), front frame H
(fork and handlebar) and front wheel F; the wheels are axisymmetric (``IRzz = IRxx``,
``IFzz = IFxx``) and the bodies symmetric about the x-z plane.  The degrees of freedom of the
linearised model are ``q = (phi, delta)``: the lean angle phi of the rear frame (positive
leaning right) and the steer angle delta (positive turning right, about the steer axis, which
is tilted back from the vertical by lam).  ``f = (T_phi, T_delta)`` are the action-reaction
lean and steer torques (N m).  Forward speed v (m/s) is constant.

Equations of motion (eq. (A 1) and section 4):

.. math::  \mathbf{M}\,\ddot q + v\,\mathbf{C}_1\,\dot q + (g\,\mathbf{K}_0 + v^2 \mathbf{K}_2)\,q = f

with ``M``, ``C1``, ``K0``, ``K2`` computed from the parameters of Table 1 by the formulas
of Appendix A, eqs (A 1)-(A 23), written out in :func:`canonical_matrices_kernel`:
total mass and mass centre of the whole bicycle (T), the front assembly A = H + F, the
perpendicular distance uA of the front assembly's mass centre ahead of the steer axis, the
front assembly's inertias about the steer axis, the trail ratio ``mu = c cos(lam)/w`` and the
gyrostatic coefficients ``S_R = IRyy/rR``, ``S_F = IFyy/rF``, ``S_T = S_R + S_F`` and
``S_A = mA uA + mu mT xT``.

First-order form: states ``x = (phi, delta, phi_dot, delta_dot)`` (rad, rad, rad/s, rad/s),
inputs ``u = (T_phi, T_delta)`` (N m), ``x' = A x + B u`` with

``A = [[0, I], [-M^-1 (g K0 + v^2 K2), -v M^-1 C1]]``, ``B = [[0], [M^-1]]``.

Unlike the Yeh & Chen model there are no tyres, so v = 0 is a valid speed (Table 2 lists its
eigenvalues); negative speeds are refused as ``NONPOSITIVE_SPEED`` to keep the engine's
"forward speed" convention.  Stability classes, tolerances and boundary refinement are those
of :mod:`jaxmoto.core.stability`.
"""

from .api import (
    canonical_matrices,
    classify,
    critical_speeds,
    eigenvalues,
    stability_boundaries,
    stable_intervals,
    state_matrix,
)
from .bicycleparameters import read_benchmark_text, read_bicycleparameters, read_yaml
from .matrices import CanonicalMatrices
from .matrices import canonical_matrices_kernel as canonical_matrices_kernel
from .matrices import descriptor_kernel as descriptor_kernel
from .matrices import state_space_kernel as state_space_kernel
from .matrices import validity_kernel as validity_kernel
from .model import WHIPPLE
from .params import (
    INPUTS,
    MEIJAARD_2007,
    PARAMETER_NAMES,
    PARAMETERS,
    SPEED_RANGE,
    STATES,
    WhippleParams,
    meijaard_2007,
)

__all__ = [
    "INPUTS",
    "MEIJAARD_2007",
    "PARAMETERS",
    "PARAMETER_NAMES",
    "SPEED_RANGE",
    "STATES",
    "WHIPPLE",
    "CanonicalMatrices",
    "WhippleParams",
    "canonical_matrices",
    "classify",
    "critical_speeds",
    "eigenvalues",
    "meijaard_2007",
    "read_benchmark_text",
    "read_bicycleparameters",
    "read_yaml",
    "stability_boundaries",
    "stable_intervals",
    "state_matrix",
]
