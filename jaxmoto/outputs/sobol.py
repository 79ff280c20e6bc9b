r"""Global sensitivities: Sobol indices of a per-design quantity from a ``saltelli`` survey.

For a quantity ``Y = f(X_1, ..., X_D)`` of the varied parameters, each drawn uniformly from its
``[min, max]`` range (independently), the first-order and total Sobol indices of parameter ``i``
are

.. math::  S_i = \frac{\operatorname{Var}(\operatorname{E}[Y \mid X_i])}{\operatorname{Var}(Y)}, \qquad
           S_{Ti} = \frac{\operatorname{E}[\operatorname{Var}(Y \mid X_{\sim i})]}{\operatorname{Var}(Y)},

dimensionless: ``S_i`` is the share of the variance of ``Y`` that ``X_i`` explains alone, ``S_Ti``
the share in which ``X_i`` takes part at all (alone or with others; ``S_Ti >= S_i``, and
``sum S_i = 1`` for an additive ``f``).  They are global: averaged over the whole box, unlike the
local elasticities of :func:`jaxmoto.elasticities` at one design.

The estimators are SALib's (:func:`SALib.analyze.sobol.analyze`, Saltelli et al. 2010 for
``S_i``, Jansen's for ``S_Ti``, bootstrap confidence intervals), fed with the survey's stored
``/designs/<quantity>`` in the order in which :mod:`jaxmoto.survey.sampling` drew the designs
with SALib's own sampler; no estimator is written here.

Missing values.  A quantity is NaN for an invalid design and, for a critical speed, where none
lies in the survey's speed range.  SALib's estimators have no notion of a missing value (one NaN
makes every index NaN), so :func:`sobol_indices` asks what to do (``nan=``): ``"raise"`` (the
default) refuses with the counts and these choices; ``"drop"`` drops every base sample whose
block of ``2D + 2`` designs holds a NaN (Saltelli's estimators need whole blocks), so the indices
describe the designs where the quantity exists, a conditional and possibly biased picture (the
number dropped is reported and stored); a number substitutes that value for every NaN (for
example the speed range's end for a critical speed "beyond the range").
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..survey.quantities import check_quantity
from ..survey.registry import get_model
from .schema import SENSITIVITY_GROUP, paths

__all__ = ["INDICES", "SobolIndices", "read_sobol_indices", "sobol_indices", "store_sobol_indices"]

#: The per-parameter entries of a :class:`SobolIndices` row.
INDICES = ("S1", "ST", "S1_conf", "ST_conf")


@dataclasses.dataclass(frozen=True)
class SobolIndices(Mapping):
    """Sobol indices of one quantity: ``indices[parameter]`` is ``{"S1", "ST", "S1_conf", "ST_conf"}``
    (floats; ``*_conf`` the half-width of the bootstrap confidence interval at ``conf_level``), in
    the survey's parameter order.  ``n_base``: base samples used (``n_base_dropped`` dropped by
    ``nan="drop"``)."""

    quantity: str
    rows: Mapping[str, Mapping[str, float]]
    n_base: int
    n_base_dropped: int = 0
    nan: str = "raise"
    conf_level: float = 0.95
    num_resamples: int = 100
    seed: int = 0

    def __getitem__(self, name):
        return self.rows[name]

    def __iter__(self):
        return iter(self.rows)

    def __len__(self):
        return len(self.rows)

    def by_total(self) -> list[str]:
        """Parameter names by decreasing ``ST`` (then ``S1``)."""
        return sorted(self.rows, key=lambda k: (-self.rows[k]["ST"], -self.rows[k]["S1"]))

    def table(self) -> str:
        """The indices as a Markdown table, parameters sorted by ``ST``."""
        pct = f"{100 * self.conf_level:g} %"
        lines = [f"| parameter | S1 | ± ({pct}) | ST | ± ({pct}) |", "|---|---|---|---|---|"]
        for k in self.by_total():
            r = self.rows[k]
            lines.append(f"| {k} | {r['S1']:.3f} | {r['S1_conf']:.3f} | {r['ST']:.3f} | {r['ST_conf']:.3f} |")
        return "\n".join(lines)


def sobol_indices(path_or_result, quantity: str, *, nan="raise", conf_level: float = 0.95,
                  num_resamples: int = 100, seed: int = 0) -> SobolIndices:  # fmt: skip
    r"""First-order and total Sobol indices of a per-design quantity of a ``saltelli`` survey.

    .. math::  S_i = \operatorname{Var}(\operatorname{E}[Y|X_i]) / \operatorname{Var}(Y), \quad
               S_{Ti} = \operatorname{E}[\operatorname{Var}(Y|X_{\sim i})] / \operatorname{Var}(Y)

    (dimensionless; :func:`SALib.analyze.sobol.analyze`, see the module docstring).

    Parameters
    ----------
    path_or_result : str, Path or SurveyResult
        A finished survey file sampled with ``[sampling] method = "saltelli"`` (or its
        :func:`jaxmoto.open_survey` result).  Only the datasets needed are read from a path.
    quantity : str
        A per-design quantity, the dataset path under ``/designs``: ``"critical_speed/<name>"``
        or ``"stable_width/<control>"`` (:func:`jaxmoto.survey.quantities.quantity_names`).
    nan : "raise", "drop" or float
        What to do where the quantity is NaN (an invalid design; a critical speed not in the
        speed range): ``"raise"`` a ValueError with the counts, ``"drop"`` the base samples whose
        blocks hold a NaN, or count a NaN as this value (m/s).
    conf_level : float
        Level of the bootstrap confidence intervals, in (0, 1).
    num_resamples : int
        Bootstrap resamples.
    seed : int
        Seed of the bootstrap (the indices do not depend on it, their ``*_conf`` do, slightly).

    Returns
    -------
    SobolIndices: ``indices[parameter]["S1" | "ST" | "S1_conf" | "ST_conf"]``.

    Raises
    ------
    ValueError
        A file not sampled with ``saltelli``, an incomplete file, an unknown quantity (a
        :class:`jaxmoto.SpecError`), a quantity the file does not hold, NaN values under
        ``nan="raise"``, a constant quantity (no variance to apportion).
    """
    if not (isinstance(nan, str) and nan in ("raise", "drop")) and not (
        isinstance(nan, (int, float)) and not isinstance(nan, bool) and math.isfinite(nan)
    ):
        raise ValueError(f"nan must be 'raise', 'drop' or a finite number, got {nan!r}")
    if not 0 < conf_level < 1:
        raise ValueError(f"conf_level must be in (0, 1), got {conf_level!r}")
    if not (isinstance(num_resamples, int) and num_resamples >= 2):
        raise ValueError(f"num_resamples must be an integer >= 2, got {num_resamples!r}")
    where, attrs, complete, read = _source(path_or_result)
    survey = json.loads(attrs["survey"])
    method = survey["sampling"]["method"]
    if method != "saltelli":
        raise ValueError(f"{where} was sampled with method {method!r}; Sobol indices need a survey with "
                         '[sampling] method = "saltelli"')  # fmt: skip
    if attrs["stage"] != "complete" or not complete.all():
        raise ValueError(f"{where} is incomplete ({int(complete.sum())} of {complete.size} chunks computed); "
                         f"finish it first: python -m jaxmoto survey SPEC.toml --out {where} --resume")  # fmt: skip
    try:
        model = get_model(survey["model"])
    except ValueError as exc:
        raise ValueError(f"{where}: cannot load its model to check the quantity: {exc}") from None
    check_quantity(model, quantity)
    names = list(survey["parameters"])
    D, N = len(names), int(survey["sampling"]["count"])
    y = read(paths.quantity(quantity))
    if y is None:
        raise ValueError(f"{where} has no /designs/{quantity}")  # a SurveyResult built by hand; files have all
    y = np.asarray(y, dtype=np.float64)
    X = np.column_stack([read(paths.parameter(k)) for k in names])
    if y.shape != (N * (2 * D + 2),) or not _is_saltelli(X, N, D):
        raise ValueError(f"{where}: its {y.size} designs are not a Saltelli design of N = {N} base samples over "
                         f"{D} parameters ({N * (2 * D + 2)} designs, SALib's order)")  # fmt: skip
    y, dropped = _missing(y, nan, N, D, where, quantity, read(paths.valid), survey["speeds"])
    if np.ptp(y) == 0:
        raise ValueError(f"{quantity} is the same ({y[0]:g}) for every design of {where}: no variance to apportion")
    from SALib.analyze import sobol as salib_sobol

    problem = {"num_vars": D, "names": names, "bounds": [[survey["parameters"][k]["min"],
                                                          survey["parameters"][k]["max"]] for k in names]}  # fmt: skip
    # A Generator, not the int: SALib treats seed=0 as "no seed" (``if seed:``) and draws the
    # bootstrap from NumPy's global state.
    si = salib_sobol.analyze(problem, y, calc_second_order=True, num_resamples=num_resamples,
                             conf_level=conf_level, seed=np.random.default_rng(seed))  # fmt: skip
    rows = {k: {i: float(si[i][j]) for i in INDICES} for j, k in enumerate(names)}
    return SobolIndices(quantity, rows, N - dropped, dropped, str(nan), float(conf_level), num_resamples, seed)


def _source(path_or_result):
    """``(label, root attrs, chunk record, read(dataset path) -> array or None)`` of a file or result."""
    from .reader import SurveyResult, _open_survey_file

    if isinstance(path_or_result, SurveyResult):
        r = path_or_result

        def read(p):
            node = r.designs
            for part in p.split("/")[1:]:
                if not isinstance(node, dict) or part not in node:
                    return None
                node = node[part]
            return node

        return str(r.path), r.attrs, np.asarray(r.complete, bool), read
    path = Path(path_or_result)
    data = {}
    with _open_survey_file(path) as f:
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        complete = f[paths.chunk_complete][()].astype(bool)
        survey = json.loads(attrs["survey"])
        wanted = [paths.valid, *(paths.parameter(k) for k in survey.get("parameters", {}))]
        wanted += [paths.quantity(f"{g}/{n}") for g in ("critical_speed", "stable_width") if paths.quantity(g) in f
                   for n in f[paths.quantity(g)]]  # fmt: skip
        data = {p: f[p][()] for p in wanted if p in f}
    return str(path), attrs, complete, data.get


def _is_saltelli(X: np.ndarray, N: int, D: int) -> bool:
    """Whether the rows are SALib's blocks ``A, AB_1..AB_D, BA_1..BA_D, B`` (AB_j: A with column j of B)."""
    if X.shape != (N * (2 * D + 2), D):
        return False
    blocks = X.reshape(N, 2 * D + 2, D)
    A, B = blocks[:, :1], blocks[:, -1:]
    eye = np.eye(D, dtype=bool)
    return bool(np.array_equal(blocks[:, 1 : D + 1], np.where(eye, B, A))
                and np.array_equal(blocks[:, D + 1 : 2 * D + 1], np.where(eye, A, B)))  # fmt: skip


def _missing(y, nan, N, D, where, quantity, valid, speeds):
    """``(y with NaNs handled, base samples dropped)`` under the policy ``nan``."""
    bad = ~np.isfinite(y)
    if not bad.any():
        return y, 0
    blocks = bad.reshape(N, 2 * D + 2).any(axis=1)
    if nan == "raise":
        invalid = int(np.sum(bad & (valid != 0)))
        raise ValueError(
            f"{quantity} is NaN for {int(bad.sum())} of {y.size} designs of {where} ({invalid} invalid, "
            f"{int(bad.sum()) - invalid} with none in the speed range {speeds['start']:g}-{speeds['stop']:g} m/s); "
            f"choose nan='drop' (--nan drop: drop the {int(blocks.sum())} of {N} base samples whose designs "
            f"hold them) or nan=VALUE (--nan VALUE: count them as VALUE, e.g. {speeds['stop']:g})"
        )
    if nan == "drop":
        if int(N - blocks.sum()) < 2:
            raise ValueError(f"{quantity}: only {int(N - blocks.sum())} of {N} base samples of {where} have no NaN; "
                             "too few to estimate Sobol indices")  # fmt: skip
        return y.reshape(N, 2 * D + 2)[~blocks].ravel(), int(blocks.sum())
    return np.where(bad, float(nan), y), 0


def store_sobol_indices(path, indices: SobolIndices) -> None:
    """Write ``indices`` into the finished survey file ``path`` as ``/sensitivity/<quantity>/``
    (:func:`jaxmoto.outputs.schema.sensitivity_datasets`), replacing an earlier group of that
    quantity; under the writer lock (:func:`jaxmoto.outputs.hdf5.writer_lock`), flushed."""
    import datetime as dt

    import h5py

    from .hdf5 import writer_lock
    from .schema import cf_attributes, sensitivity_datasets

    path = Path(path)
    group = f"{SENSITIVITY_GROUP}/{indices.quantity}"
    names = list(indices)
    specs = sensitivity_datasets(indices.quantity, len(names))
    with writer_lock(path), h5py.File(path, "r+") as f:
        if f.attrs.get("stage") != "complete":  # a running survey's file is written by its writer only
            raise ValueError(f"{path} is not a finished survey; Sobol indices are stored in finished files only")
        if group in f:
            del f[group]
        g = f.require_group(group)
        for k, v in {"quantity": indices.quantity, "estimator": "SALib.analyze.sobol.analyze (Saltelli 2010, Jansen)",
                     "n_base": indices.n_base, "n_base_dropped": indices.n_base_dropped, "nan": indices.nan,
                     "conf_level": indices.conf_level, "num_resamples": indices.num_resamples,
                     "seed": indices.seed, "salib_version": _salib_version(),
                     "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds")}.items():  # fmt: skip
            g.attrs[k] = v
        scale = None
        for d in specs:
            key = d.path.rpartition("/")[2]
            if key == "parameter":
                ds = g.create_dataset(key, data=np.array(names, dtype=object), dtype=h5py.string_dtype())
                ds.make_scale("parameter")  # the group's own dimension: its coordinate variable
                ds.attrs["_Netcdf4Dimid"] = np.int32(_next_dimid(f))
                scale = ds
            else:
                ds = g.create_dataset(key, data=np.array([indices[n][key] for n in names], dtype=np.float64))
                ds.dims[0].attach_scale(scale)
            for a, v in cf_attributes(d).items():
                ds.attrs[a] = v
        f.flush()


def _next_dimid(f) -> int:
    """One more than the largest ``_Netcdf4Dimid`` in the file (netCDF-C numbers dimensions file-wide)."""
    ids = []

    def visit(_, obj):
        if "_Netcdf4Dimid" in obj.attrs:
            ids.append(int(obj.attrs["_Netcdf4Dimid"]))

    f.visititems(visit)
    return max(ids, default=-1) + 1


def _salib_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("SALib")
    except PackageNotFoundError:
        return "unknown"


def read_sobol_indices(path, quantity: str) -> SobolIndices | None:
    """The indices stored by :func:`store_sobol_indices` for ``quantity`` (``None`` if none are)."""
    from .reader import _open_survey_file

    with _open_survey_file(Path(path)) as f:
        group = f"{SENSITIVITY_GROUP}/{quantity}"
        if group not in f:
            return None
        g = f[group]
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in g["parameter"][()]]
        rows = {n: {k: float(g[k][j]) for k in INDICES} for j, n in enumerate(names)}
        a = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in g.attrs.items()}
        return SobolIndices(quantity, rows, int(a["n_base"]), int(a["n_base_dropped"]), str(a["nan"]),
                            float(a["conf_level"]), int(a["num_resamples"]), int(a["seed"]))  # fmt: skip
