"""The generic stability core: the model protocol and everything derived from it, for any model.

* :mod:`~jaxmoto.core.protocol` -- :class:`LinearModel` (``M x' = sum_k U^k A_k x``) and
  :class:`CriticalSpeed`;
* :mod:`~jaxmoto.core.extensions` -- the typed extension points a model may add (reason codes,
  per-design outputs, steady state, consistency);
* :mod:`~jaxmoto.core.polynomial` -- characteristic polynomials in lambda and U, Routh and
  Sturm counts, Hurwitz determinants;
* :mod:`~jaxmoto.core.stability` -- classes, tolerances, boundaries and their refinement,
  stable intervals;
* :mod:`~jaxmoto.core.analysis` -- the single-point API for any model, model first
  (``jaxmoto.critical_speeds(model, p)``, or ``(p)`` where the design names its model);
* :mod:`~jaxmoto.core.validity` -- reason codes, parameter metadata and domain rules;
* :mod:`~jaxmoto.core.linalg` -- LAPACK-free small solves.
"""

from .protocol import DOMAINS, CriticalSpeed, LinearModel
from .stability import Boundary, BoundaryKind, StabilityClass
from .validity import ParamInfo, Validity

__all__ = ["DOMAINS", "Boundary", "BoundaryKind", "CriticalSpeed", "LinearModel", "ParamInfo", "StabilityClass",
           "Validity"]  # fmt: skip
