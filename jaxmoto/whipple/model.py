"""The Whipple benchmark as an instance of the model protocol (:class:`jaxmoto.LinearModel`):
control ``"free"`` (hands-off), critical speeds weave and capsize from its boundaries."""

from __future__ import annotations

from ..core.protocol import CriticalSpeed, LinearModel
from .matrices import _describe_invalid, descriptor_kernel, validity_kernel
from .params import MEIJAARD_2007, PARAMETERS, STATES, WhippleParams, meijaard_2007

__all__ = ["WHIPPLE"]


_WEAVE_DOC = "lowest speed where the weave pair becomes stable (oscillatory boundary)"


_CAPSIZE_DOC = "lowest speed where the capsize real eigenvalue becomes unstable"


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
    extras={"parameter_info": PARAMETERS, "validity": validity_kernel, "describe_invalid": _describe_invalid},
)
