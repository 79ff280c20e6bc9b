"""The Whipple benchmark as an instance of the model protocol (:class:`jaxmoto.LinearModel`):
control ``"free"`` (hands-off), critical speeds weave and capsize from its boundaries."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..core.extensions import ReasonCodes
from ..core.protocol import CriticalSpeed, LinearModel
from .matrices import _describe_invalid, descriptor_kernel, validity_kernel
from .params import INPUTS, MEIJAARD_2007, PARAMETERS, SPEED_RANGE, STATES, WhippleParams, meijaard_2007

__all__ = ["WHIPPLE", "name_modes"]


_WEAVE_DOC = "lowest speed where the weave pair becomes stable (oscillatory boundary)"


_CAPSIZE_DOC = "lowest speed where the capsize real eigenvalue becomes unstable"


def _inputs(p, control):
    """Lean and steer torques ``(T_phi, T_delta)`` (N m, :data:`INPUTS`), the right-hand side f of
    ``M q'' + v C1 q' + (g K0 + v^2 K2) q = f``: in the descriptor ``blockdiag(I, M) x' = ...`` they
    drive the rate rows, no speed dependence."""
    del control
    one = jnp.ones_like(jnp.asarray(p.mB))
    e = jnp.eye(4, dtype=one.dtype)
    return {name: {0: e[2 + i] * one} for i, name in enumerate(INPUTS)}


def name_modes(lam, vectors, U, control):
    """Names of the benchmark's modes at one speed (Meijaard et al. 2007, section 5 and Fig. 3).

    A complex pair is the *weave*.  Of the real eigenvalues, sorted by decreasing real part, the
    most negative is *caster* (steer-dominated, fast) and the one above it *capsize* (lean-dominated,
    slow); any real roots above those are *weave*: below about 0.7 m/s for the benchmark, the two
    real roots that merge into the weave pair.

    Parameters
    ----------
    lam : (n,) complex array
        Eigenvalues (1/s), any order.
    vectors : (n, n) complex array
        Eigenvectors as columns (unused: the ordering decides; the protocol's signature).
    U : float
        Forward speed, m/s (unused).
    control : str
        ``"free"`` (unused).
    """
    del vectors, U, control
    lam = np.asarray(lam)
    scale = max(1.0, float(np.abs(lam).max()))
    real = [i for i in np.argsort(-lam.real, kind="stable") if abs(lam[i].imag) <= 1e-8 * scale]
    names = ["weave"] * len(lam)
    if real:
        names[real[-1]] = "caster"
    if len(real) > 1:
        names[real[-2]] = "capsize"
    return names


WHIPPLE = LinearModel(
    name="whipple_meijaard_2007",
    reference=(
        "J. P. Meijaard, J. M. Papadopoulos, A. Ruina and A. L. Schwab, Linearized dynamics "
        "equations for the balance and steer of a bicycle: a benchmark and review, "
        "Proc. R. Soc. A 463 (2007) 1955-1982"
    ),
    parameters={i.name: (MEIJAARD_2007[i.name], i.unit, i.meaning) for i in PARAMETERS},
    states={"free": STATES},
    descriptor=descriptor_kernel,
    controls=("free",),
    domains={i.name: i.constraint for i in PARAMETERS},
    parameter_sets={"meijaard_2007": meijaard_2007},
    critical_speeds={
        "weave": CriticalSpeed("free", "oscillatory", -1, _WEAVE_DOC),
        "capsize": CriticalSpeed("free", "divergence", +1, _CAPSIZE_DOC),
    },
    min_speed="nonnegative",
    to_params=lambda d: WhippleParams(**d),
    from_params=lambda p: p.to_dict(),
    speed_range=SPEED_RANGE,
    params_type=WhippleParams,
    parameter_table=PARAMETERS,
    reason_codes=ReasonCodes(validity_kernel, _describe_invalid),
    inputs=_inputs,
    mode_names=name_modes,
)
