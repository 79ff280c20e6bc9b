r"""Read the Whipple bicycle parameter sets of BicycleParameters into :mod:`jaxmoto.whipple`.

BicycleParameters (J. K. Moore, https://github.com/moorepants/BicycleParameters) measures
real bicycles and stores the result in the benchmark parameterisation of Meijaard et al.
(2007), Table 1, under the same symbols jaxmoto uses (:data:`jaxmoto.whipple.PARAMETER_NAMES`:
``w c lam g rR mR IRxx IRyy xB zB mB ...``), in SI units: m, kg, rad, m/s^2, kg m^2, with the
paper's axes (x forward, y right, z down from the rear contact, so heights are negative z and
inertias are about each body's mass centre).  Two file formats are read here; the parsers are
written from the formats as BicycleParameters documents and writes them, not from its code.

Benchmark text files (``data/bicycles/<Bike>/Parameters/<Bike>Benchmark.txt``, written by
``bicycleparameters.io.write_parameter_text_file`` and read by
``bicycleparameters.io.load_parameter_text_file``; see :func:`read_benchmark_text`)::

    # a comment line
    IBxx = 9.2+/-0.1
    c = 0.08 +/- 0.01        # trailing comments are allowed
    g = 9.81                 # no uncertainty: exact
    t = 0.1+/-0.01, 0.12+/-0.02   # several values are averaged

YAML parameter sets (``bicycleparameters/tests/parameter_sets/*.yml``, written by
``ParameterSet.to_yaml`` of ``bicycleparameters/parameter_sets.py``; see :func:`read_yaml`),
either a flat mapping ``IBxx: 9.2`` ... or the ``to_yaml`` layout::

    parameterization: benchmark   # or Meijaard2007 (the ParameterSet class name)
    parameters: benchmark         # which bicycle: a label, not the values
    rider: true                   # body B includes the rider
    description: ...
    values:
      IBxx: 9.2
      ...

Names beyond jaxmoto's 26 (:data:`EXTRA_NAMES`) are checked against what jaxmoto's model
assumes, never silently dropped when they would change the answer:

* ``IRzz``/``IFzz`` must equal ``IRxx``/``IFxx`` (jaxmoto's wheels are axisymmetric);
* ``yB``, ``yH``, products of inertia with a y index (``IBxy``, ``IByz``, ...) and the wheels'
  ``IRxz``/``IFxz`` must be zero (bodies symmetric about the x-z plane);
* the split-fork components G and S (``mG``, ``xG``, ``IGxx``, ... written for the bicycles
  whose fork was measured in two parts, e.g. ``RigidBenchmark.txt``) are ignored, because
  BicycleParameters already combines them into the front frame H (``mH``, ``xH``, ``zH``,
  ``IH..``); ``mG + mS`` is checked against ``mH``;
* ``v`` (the YAML sets' nominal forward speed) is ignored: speed is an argument of every
  :mod:`jaxmoto.whipple` function, not a parameter.

"Equal" and "zero" mean within one combined standard uncertainty (the ``+/-`` values, which
BicycleParameters propagates as standard deviations) plus a relative tolerance ``rtol``
(default 1e-9) and an absolute 1e-12.  Any other name is an error naming it; so is a missing
parameter.  Errors are ``ValueError`` (``FileNotFoundError`` for a missing file) with a
one-line message that starts with the file's path.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping
from os import PathLike
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from .params import PARAMETER_NAMES, WhippleParams

__all__ = [
    "EXTRA_NAMES",
    "ParameterFile",
    "read_benchmark_text",
    "read_bicycleparameters",
    "read_yaml",
    "to_whipple_params",
]

#: Names that must equal another parameter (the wheels are axisymmetric).
_EQUAL_TO = {"IRzz": "IRxx", "IFzz": "IFxx"}
#: Names that must be zero: y offsets and the products of inertia that vanish for bodies
#: symmetric about the x-z plane, and the wheels' xz product (axisymmetric about y).
_ZERO = (
    "yB",
    "yH",
    "yR",
    "yF",
    *(f"I{body}{ij}" for body in "BHRF" for ij in ("xy", "yz")),
    "IRxz",
    "IFxz",
)
#: The split-fork component bodies that BicycleParameters combines into H.
_FORK_PARTS = tuple(
    name
    for part in "GS"
    for name in (*(f"{q}{part}" for q in "mxyz"), *(f"I{part}{ij}" for ij in ("xx", "yy", "zz", "xz", "xy", "yz")))
)

#: Names BicycleParameters may write besides :data:`jaxmoto.whipple.PARAMETER_NAMES`, and
#: what :func:`to_whipple_params` does with each.
EXTRA_NAMES: dict[str, str] = {
    **{n: f"checked equal to {other} (axisymmetric wheel)" for n, other in _EQUAL_TO.items()},
    **{n: "checked zero (bicycle symmetric about the x-z plane)" for n in _ZERO},
    **{n: "ignored: split-fork component, already combined into H (mG + mS checked = mH)" for n in _FORK_PARTS},
    "v": "ignored: forward speed is an argument of the jaxmoto.whipple functions",
}

#: Top-level keys of the ``ParameterSet.to_yaml`` layout besides ``values``.
_YAML_METADATA = ("parameterization", "parameters", "rider", "description")
#: ``parameterization`` labels of the benchmark (Meijaard 2007) symbols.
_YAML_BENCHMARK = ("benchmark", "Meijaard2007")

_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_PM = r"\s*(?:\+/-|±)\s*"
#: ``value``, ``value+/-unc`` (also ``±``) or the ``(value+/-unc)e-05`` form of the
#: ``uncertainties`` package's ``str()``, which BicycleParameters' writer uses.
_VALUE = re.compile(
    rf"^(?:(?P<v>{_NUMBER})(?:{_PM}(?P<u>{_NUMBER}))?"
    rf"|\(\s*(?P<pv>{_NUMBER}){_PM}(?P<pu>{_NUMBER})\s*\)(?P<e>[eE][+-]?\d+))$"
)
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class ParameterFile(NamedTuple):
    """What a BicycleParameters file holds, under its own names (no mapping or checks).

    Attributes
    ----------
    values : dict[str, float]
        Nominal values, SI units, in file order.
    uncertainties : dict[str, float]
        Standard uncertainty of each value, same units (0.0 where the file gives none; the
        YAML format carries none).
    metadata : dict[str, Any]
        The YAML ``to_yaml`` layout's ``parameterization``, ``parameters``, ``rider`` and
        ``description`` where present; empty for text files.
    """

    values: dict[str, float]
    uncertainties: dict[str, float]
    metadata: dict[str, Any]


def _lines(path: Path) -> list[str]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such BicycleParameters parameter file")
    return path.read_text(encoding="utf-8").splitlines()


def _parse_value(text: str) -> tuple[float, float] | None:
    """``(nominal, uncertainty)`` of one ``value[+/-unc]`` entry, or None if malformed."""
    m = _VALUE.match(text.strip())
    if m is None:
        return None
    if m["v"] is not None:
        return float(m["v"]), abs(float(m["u"])) if m["u"] is not None else 0.0
    scale = float("1" + m["e"])
    return float(m["pv"]) * scale, abs(float(m["pu"])) * scale


def read_benchmark_text(path: str | PathLike) -> ParameterFile:
    """Read a BicycleParameters benchmark parameter text file.

    Format (BicycleParameters ``bicycleparameters/io.py``, ``load_parameter_text_file`` and
    ``write_parameter_text_file``; files ``data/bicycles/<Bike>/Parameters/<Bike>Benchmark.txt``):
    one ``name = value`` per line, ``value`` either a number or ``nominal+/-uncertainty``
    (spaces around ``+/-`` allowed; ``±`` and the ``(nominal+/-uncertainty)e-05`` form that
    the ``uncertainties`` package prints are accepted too).  A line whose first character is
    ``#`` is a comment and ``#`` starts a trailing comment.  Several comma-separated values
    are averaged, as BicycleParameters does: the nominal values' mean, with uncertainty
    ``sqrt(sum u_i^2) / n`` (independent errors).  Blank lines are skipped.  Units are SI as
    BicycleParameters writes them (m, kg, rad, m/s^2, kg m^2; see
    :data:`jaxmoto.whipple.PARAMETERS`).

    Differences from BicycleParameters' reader, all stricter or more tolerant of layout:
    blank and indented comment lines are skipped (BicycleParameters fails on them), a name
    given twice is an error (BicycleParameters keeps the last), and a plain number in a
    comma list with ``+/-`` entries counts as exact (BicycleParameters' ``ufloat_fromstr``
    would give it one unit of its last digit).

    Parameters
    ----------
    path : str or path-like
        The text file.

    Returns
    -------
    ParameterFile
        ``values`` and ``uncertainties`` under the file's names (all of them, extras
        included); ``metadata`` is empty.

    Raises
    ------
    FileNotFoundError
        If ``path`` is not a file.
    ValueError
        For a line that is not ``name = value``, a value that is not a finite number with an
        optional ``+/-`` uncertainty, or a repeated name; the message gives path and line.
    """
    path = Path(path)
    values: dict[str, float] = {}
    uncertainties: dict[str, float] = {}
    for lineno, raw in enumerate(_lines(path), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        where = f"{path}:{lineno}"
        name, eq, rhs = (part.strip() for part in line.partition("="))
        if not eq or not _NAME.match(name):
            raise ValueError(
                f"{where}: malformed line {raw.strip()!r}; expected 'name = value' or 'name = value+/-unc'"
            )
        entries = [_parse_value(item) for item in rhs.split(",")]
        if any(e is None for e in entries):
            raise ValueError(f"{where}: malformed value {rhs!r} for {name}; expected a number or 'value+/-uncertainty'")
        if name in values:
            raise ValueError(f"{where}: {name} is given twice")
        n = len(entries)
        values[name] = math.fsum(v for v, _ in entries) / n
        uncertainties[name] = math.sqrt(math.fsum(u * u for _, u in entries)) / n
    return ParameterFile(values, uncertainties, {})


def _yaml_number(value: Any, name: str, path: Path) -> float:
    # PyYAML follows YAML 1.1, where '1e-05' (no dot) is a string, not a float.
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ValueError(f"{path}: {name} = {value!r} is not a number")
    try:
        number = float(value)
    except ValueError:
        raise ValueError(f"{path}: {name} = {value!r} is not a number") from None
    if not math.isfinite(number):
        raise ValueError(f"{path}: {name} = {value!r} is not a finite number")
    return number


def read_yaml(path: str | PathLike) -> ParameterFile:
    """Read a BicycleParameters YAML parameter set.

    Format (BicycleParameters ``bicycleparameters/parameter_sets.py``, ``ParameterSet.to_yaml``
    and ``_from_yaml``; files ``bicycleparameters/tests/parameter_sets/benchmark-*.yml``): a
    mapping, either flat (``IBxx: 9.2`` per line, as in ``benchmark-browser.yml``) or the
    ``to_yaml`` layout with the numbers under ``values`` and the metadata keys
    ``parameterization`` (the symbol set: ``benchmark`` or ``Meijaard2007`` for
    Meijaard et al. (2007), Table 1), ``parameters`` (a label naming the bicycle), ``rider``
    (whether body B includes a rider) and ``description``.  Values are plain numbers in SI
    units (m, kg, rad, m/s^2, kg m^2); the format has no uncertainties.  Read with
    ``yaml.safe_load``; numbers that PyYAML's YAML 1.1 rules leave as strings (``1e-05``,
    written without a dot) are converted.

    Parameters
    ----------
    path : str or path-like
        The ``.yml``/``.yaml`` file.

    Returns
    -------
    ParameterFile
        ``values`` under the file's names, ``uncertainties`` all 0.0, ``metadata`` the
        ``to_yaml`` keys present.

    Raises
    ------
    FileNotFoundError
        If ``path`` is not a file.
    ValueError
        For text that is not YAML, a document that is not a mapping of names to numbers,
        an unknown top-level key of the ``to_yaml`` layout, or a ``parameterization`` other
        than the benchmark one (other parameterisations, e.g. ``Moore2012`` or
        ``principal``, need a conversion that jaxmoto does not do).
    """
    path = Path(path)
    text = "\n".join(_lines(path))
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        first = " ".join(str(exc).split())
        raise ValueError(f"{path}: not valid YAML ({first})") from None
    if not isinstance(doc, Mapping):
        raise ValueError(f"{path}: expected a YAML mapping of parameter names to values, got {type(doc).__name__}")
    metadata: dict[str, Any] = {}
    if "values" in doc:
        extra = [str(k) for k in doc if k != "values" and k not in _YAML_METADATA]
        if extra:
            raise ValueError(
                f"{path}: unknown top-level key(s) {', '.join(map(repr, extra))}; "
                f"a BicycleParameters parameter set has 'values' and {', '.join(_YAML_METADATA)}"
            )
        metadata = {k: doc[k] for k in _YAML_METADATA if k in doc}
        kind = metadata.get("parameterization")
        if kind is not None and kind not in _YAML_BENCHMARK:
            raise ValueError(
                f"{path}: parameterization {kind!r} is not the benchmark (Meijaard 2007) one "
                f"({' or '.join(_YAML_BENCHMARK)}); convert it with BicycleParameters first"
            )
        doc = doc["values"]
        if not isinstance(doc, Mapping):
            raise ValueError(f"{path}: 'values' must be a mapping of parameter names to numbers")
    values: dict[str, float] = {}
    for name, value in doc.items():
        if not isinstance(name, str) or not _NAME.match(name):
            raise ValueError(f"{path}: {name!r} is not a parameter name")
        values[name] = _yaml_number(value, name, path)
    return ParameterFile(values, dict.fromkeys(values, 0.0), metadata)


def _agree(a: float, ua: float, b: float, ub: float, rtol: float) -> bool:
    return abs(a - b) <= math.hypot(ua, ub) + rtol * max(abs(a), abs(b)) + 1e-12


_KNOWN = PARAMETER_NAMES + tuple(EXTRA_NAMES)
#: Spellings of the symbols used elsewhere (BicycleParameters writes ``lam``).
_ALIASES = {"lambda": "lam", "Lambda": "lam", "lamda": "lam"}


def _unknown_message(unknown: list[str]) -> str:
    hints = []
    for name in unknown:
        close = _ALIASES.get(name) or next(iter(difflib.get_close_matches(name, _KNOWN, n=1, cutoff=0.8)), None)
        hints.append(f"{name!r} (did you mean {close!r}?)" if close else repr(name))
    return (
        f"unknown parameter name(s) {', '.join(hints)}; the benchmark parameters are "
        f"{' '.join(PARAMETER_NAMES)} (extras understood: see jaxmoto.whipple.bicycleparameters.EXTRA_NAMES)"
    )


def to_whipple_params(
    values: Mapping[str, float],
    uncertainties: Mapping[str, float] | None = None,
    *,
    rtol: float = 1e-9,
    source: str = "parameters",
) -> tuple[WhippleParams, dict[str, float]]:
    """Map BicycleParameters benchmark names to :class:`jaxmoto.whipple.WhippleParams`.

    The 26 names of :data:`jaxmoto.whipple.PARAMETER_NAMES` are taken as they are (the
    symbols, units and axes are those of Meijaard et al. (2007), Table 1, in both
    packages); the extras in :data:`EXTRA_NAMES` are checked or ignored as listed there.

    Parameters
    ----------
    values : mapping of str to float
        Nominal values under BicycleParameters' names, SI units.
    uncertainties : mapping of str to float, optional
        Standard uncertainties of (some of) ``values``; missing ones count as 0.
    rtol : float
        Relative tolerance of the equality and zero checks, on top of the combined
        uncertainty and an absolute 1e-12.
    source : str
        Where the values came from, to start error messages (e.g. the file's path).

    Returns
    -------
    (WhippleParams, dict[str, float])
        The parameters (Python floats; the :mod:`jaxmoto.whipple` functions check that they
        describe a physical bicycle when called) and the uncertainties of the 26 parameters.

    Raises
    ------
    ValueError
        Naming the unknown names, the missing parameters, or the extra that contradicts the
        model (e.g. ``IRzz != IRxx``, ``yB != 0``).
    """
    u = {name: 0.0 for name in values}
    u.update(uncertainties or {})
    unknown = [n for n in values if n not in PARAMETER_NAMES and n not in EXTRA_NAMES]
    if unknown:
        raise ValueError(f"{source}: {_unknown_message(unknown)}")
    missing = [n for n in PARAMETER_NAMES if n not in values]
    if missing:
        raise ValueError(f"{source}: missing Whipple parameter(s) {' '.join(missing)}")

    def check(name: str, target: float, target_u: float, what: str) -> None:
        if not _agree(values[name], u[name], target, target_u, rtol):
            raise ValueError(
                f"{source}: {name} = {values[name]!r}+/-{u[name]!r} but {what}; jaxmoto's Whipple model "
                "assumes axisymmetric wheels and a bicycle symmetric about the x-z plane"
            )

    for name, other in _EQUAL_TO.items():
        if name in values:
            check(name, values[other], u[other], f"{other} = {values[other]!r}+/-{u[other]!r} (must be equal)")
    for name in _ZERO:
        if name in values:
            check(name, 0.0, 0.0, "it must be 0")
    parts = [n for n in ("mG", "mS") if n in values]
    if parts and len(parts) < 2:
        raise ValueError(f"{source}: split-fork mass {parts[0]} given without its other part (mG and mS)")
    if parts:
        total, total_u = values["mG"] + values["mS"], math.hypot(u["mG"], u["mS"])
        if not _agree(values["mH"], u["mH"], total, total_u, rtol):
            raise ValueError(
                f"{source}: mH = {values['mH']!r} but the split-fork parts give mG + mS = {total!r}; "
                "the front frame H must combine G and S"
            )
    params = WhippleParams(**{name: float(values[name]) for name in PARAMETER_NAMES})
    return params, {name: float(u[name]) for name in PARAMETER_NAMES}


def _is_yaml(path: Path) -> bool:
    suffix = path.suffix.lower()
    if suffix in (".yml", ".yaml"):
        return True
    if suffix == ".txt":
        return False
    # By content: the first line that is neither blank nor a comment is 'name = value' in a
    # text file and 'name: value' (or 'values:') in YAML.
    for raw in _lines(path):
        line = raw.split("#", 1)[0].strip()
        if line:
            return "=" not in line
    return False


def read_bicycleparameters(
    path: str | PathLike, *, with_uncertainties: bool = False, rtol: float = 1e-9
) -> WhippleParams | tuple[WhippleParams, dict[str, float]]:
    """Read a BicycleParameters benchmark parameter file (text or YAML) as WhippleParams.

    The format is chosen by extension (``.txt``: :func:`read_benchmark_text`; ``.yml`` or
    ``.yaml``: :func:`read_yaml`) or, for any other name, by content (a first line of the
    form ``name = value`` is text).  The names are mapped and checked by
    :func:`to_whipple_params`; see the module docstring for the formats (BicycleParameters
    by J. K. Moore, ``bicycleparameters/io.py`` and ``bicycleparameters/parameter_sets.py``)
    and the benchmark symbols and SI units of Meijaard et al. (2007), Table 1.

    Parameters
    ----------
    path : str or path-like
        The parameter file, e.g. a ``<Bike>Benchmark.txt`` or a ``benchmark-*.yml``.
    with_uncertainties : bool
        Also return the standard uncertainties of the 26 parameters (0.0 where the file
        gives none, always for YAML).
    rtol : float
        Relative tolerance of the consistency checks of the extra names.

    Returns
    -------
    WhippleParams, or (WhippleParams, dict[str, float]) with ``with_uncertainties``
        Nominal values as Python floats, SI units.

    Raises
    ------
    FileNotFoundError
        If ``path`` is not a file.
    ValueError
        For a malformed file, unknown or missing names, or an extra that contradicts the
        model; the one-line message starts with the path.

    Examples
    --------
    >>> from jaxmoto import whipple
    >>> p = whipple.read_bicycleparameters("BrowserBenchmark.txt")  # doctest: +SKIP
    >>> whipple.critical_speeds(p)  # doctest: +SKIP
    """
    path = Path(path)
    read = read_yaml if _is_yaml(path) else read_benchmark_text
    parsed = read(path)
    params, uncertainties = to_whipple_params(parsed.values, parsed.uncertainties, rtol=rtol, source=str(path))
    return (params, uncertainties) if with_uncertainties else params
