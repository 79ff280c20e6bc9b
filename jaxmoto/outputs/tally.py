"""What a survey's live view adds up as chunks arrive, in NumPy only (no rerun).

:class:`SurveyTally` is the state behind :class:`jaxmoto.outputs.rerun.SurveyStream`: the
stability-region maps, the cumulative critical-speed histograms, the progress counters and the
root loci still to be shown.  Chunks may arrive in any order and a resumed run sees only its
remaining chunks; :meth:`SurveyTally.fill_from_file` completes the tallies from the finished
HDF5 file, so the final tallies are those of one in-order pass over every chunk.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .schema import CLASS_UNSET, paths

__all__ = ["HISTOGRAM_BINS", "MAX_SCATTER", "Locus", "SurveyTally", "design_eigenvalues", "map_axes"]

#: Equal-width bins of the critical-speed histograms over the survey's speed range.
HISTOGRAM_BINS = 40
#: Most designs drawn in the map of a sampled (non-grid) survey: those with index below it.
MAX_SCATTER = 20_000


def map_axes(spec) -> tuple[str, str] | None:
    """The two parameters of the stability-region maps: ``spec.rerun.map``, else the first two varied.

    Parameters
    ----------
    spec : jaxmoto.survey.SurveySpec
        The survey.

    Returns
    -------
    (str, str) or None
        ``(x, y)``; None when the survey varies fewer than two parameters or names one twice.
    """
    axes = spec.rerun.map
    if axes is None:
        axes = spec.varied[:2] if len(spec.varied) >= 2 else None
    if axes is None or axes[0] == axes[1]:
        return None
    return tuple(axes)


@dataclasses.dataclass(frozen=True)
class Locus:
    """The root locus of one design, ready to draw.

    Attributes
    ----------
    design : int
        Design index.
    valid : int
        Its :class:`jaxmoto.Validity` code; not 0: non-physical, no eigenvalues.
    eigenvalues : dict of str to numpy.ndarray
        Control -> ``(S, n)`` complex eigenvalues, 1/s (empty when not valid).
    extent : dict of str to (float, float, float)
        Control -> ``(x0, x1, y)`` of the axes lines drawn under every locus so far: the real axis
        from x0 to x1, the imaginary one from -y to y (controls without a finite eigenvalue yet
        are missing).
    """

    design: int
    valid: int
    eigenvalues: dict
    extent: dict


class SurveyTally:
    """The tallies of a survey's chunks (maps, histograms, progress, root loci).

    Parameters
    ----------
    spec : jaxmoto.survey.SurveySpec
        The survey being run (with the chunk size it runs with).

    Attributes
    ----------
    speeds : numpy.ndarray
        The speed grid, m/s.
    edges : numpy.ndarray
        :data:`HISTOGRAM_BINS` + 1 bin edges from the first to the last speed, m/s.
    counts : dict of str to numpy.ndarray
        Critical speed name -> int64 histogram of its finite values over the designs so far.
    axes : (str, str) or None
        The map's parameters (:func:`map_axes`).
    grid : bool
        Whether the survey is a grid (a map image) or sampled (a scatter of designs).
    maps : dict of str to numpy.ndarray or None
        Control -> int8 class codes (-2 where not yet known).  Grid: ``(len(y), len(x), S)``,
        row ``len(y) - 1 -`` y's index (y upwards), column x's index, further varied parameters
        at their first grid value.  Sampled: ``(min(D, MAX_SCATTER), S)``, by design index.
    scatter_values : dict of str to numpy.ndarray or None
        Sampled surveys: parameter -> values of the mapped designs (NaN where not yet known).
    seen : set of int
        Chunks this run logged.
    done, elapsed, points_run : int, float, int
        Chunks complete (an earlier run's included), seconds since this run started, and the
        (design, speed) points this run computed.
    """

    def __init__(self, spec):
        self.spec = spec
        self.model = spec.model_info
        self.controls = tuple(self.model.controls)
        self.speeds = np.asarray(spec.speed_grid(), dtype=np.float64)
        S = len(self.speeds)
        self.seen: set[int] = set()
        self.points_run = 0
        self.done = 0
        self.elapsed = 0.0
        self._decile = 0
        self.loci_wanted = tuple(sorted(set(spec.rerun.root_loci)))
        self.loci_done: set[int] = set()
        self._extent = {c: np.zeros(3) for c in self.controls}  # [min Re, max Re, max |Im|] so far
        self.edges = np.linspace(self.speeds[0], self.speeds[-1], HISTOGRAM_BINS + 1)
        self.counts = {n: np.zeros(HISTOGRAM_BINS, np.int64) for n in self.model.critical_speed_names}
        self.axes = map_axes(spec)
        self.grid = spec.sampling.method == "grid"
        self.maps = None
        self.scatter_values = None
        if self.axes is None:
            return
        if self.grid:
            names = [a.name for a in spec.parameters]
            self.axis_index = tuple(names.index(n) for n in self.axes)
            na, nb = (spec.grid_shape[i] for i in self.axis_index)
            self.maps = {c: np.full((nb, na, S), CLASS_UNSET, np.int8) for c in self.controls}
        else:
            n = min(spec.n_designs, MAX_SCATTER)
            self.maps = {c: np.full((n, S), CLASS_UNSET, np.int8) for c in self.controls}
            self.scatter_values = {p: np.full(n, np.nan) for p in self.axes}

    # -- adding up ---------------------------------------------------------------------
    def add_chunk(self, k: int, rows, *, done: int, elapsed: float) -> list[Locus]:
        """Add chunk ``k``'s rows to the tallies; return the root loci of its wanted designs.

        Parameters
        ----------
        k : int
            Chunk index: the rows are designs ``k * spec.chunk ...``.
        rows : dict of str to numpy.ndarray
            Dataset path (as in :mod:`jaxmoto.outputs.schema`) -> the chunk's rows.
        done : int
            Chunks complete so far (this one included).
        elapsed : float
            Seconds since the run started.
        """
        lo = k * self.spec.chunk
        n = len(rows[paths.point_class(self.controls[0])])
        self.seen.add(int(k))
        self.points_run += n * len(self.speeds)
        self.done, self.elapsed = int(done), float(elapsed)
        loci = [self._locus(i, rows, i - lo) for i in self.loci_wanted if lo <= i < lo + n and i not in self.loci_done]
        if self.maps is not None:
            self._add_to_map(lo, n, rows)
        for name in self.counts:
            self.counts[name] += self.histogram(rows[paths.critical_speed(name)])
        return loci

    def fill_from_file(self, path) -> list[Locus] | None:
        """Complete the tallies from the survey's finished HDF5 file (for chunks this run did not see).

        Parameters
        ----------
        path : str or Path
            The survey's HDF5 file.

        Returns
        -------
        list of Locus or None
            The root loci not yet returned; None (and nothing changed) when the file cannot be
            opened or is not complete.
        """
        import h5py

        try:
            f = h5py.File(Path(path), "r")
        except OSError:
            return None
        with f:
            stage = f.attrs.get("stage")
            stage = stage.decode() if isinstance(stage, bytes) else stage
            if stage != "complete":
                return None
            for name in self.counts:
                self.counts[name] = self.histogram(f[paths.critical_speed(name)][:])
            if self.maps is not None and self.grid:
                first = next(iter(self.maps.values()))
                r, col = np.nonzero(first[..., 0] == CLASS_UNSET)
                if r.size:
                    multi = [np.zeros(r.size, np.int64) for _ in self.spec.grid_shape]
                    ia, ib = self.axis_index
                    multi[ia], multi[ib] = col, first.shape[0] - 1 - r
                    idx = np.ravel_multi_index(multi, self.spec.grid_shape)
                    order = np.argsort(idx)  # h5py reads increasing indices
                    for c in self.controls:
                        self.maps[c][r[order], col[order]] = f[paths.point_class(c)][idx[order]]
            elif self.maps is not None:
                N = next(iter(self.maps.values())).shape[0]
                for c in self.controls:
                    self.maps[c][:] = f[paths.point_class(c)][:N]
                for p in self.axes:
                    self.scatter_values[p][:] = f[paths.parameter(p)][:N]
            return [self._locus(i, f, i) for i in self.loci_wanted if i not in self.loci_done]

    def histogram(self, values) -> np.ndarray:
        """Counts of the finite ``values`` in the bins :attr:`edges`.

        Parameters
        ----------
        values : array of float
            Critical speeds, m/s (NaN: none).
        """
        values = np.asarray(values, dtype=np.float64)
        return np.histogram(values[np.isfinite(values)], bins=self.edges)[0]

    # -- what to show ------------------------------------------------------------------
    @property
    def complete(self) -> bool:
        """Whether this run saw every chunk."""
        return len(self.seen) >= self.spec.n_chunks

    @property
    def points_done(self) -> int:
        """(design, speed) points complete, an earlier run's included."""
        prior = max(self.done - len(self.seen), 0)
        return min(self.spec.n_points, self.points_run + prior * self.spec.chunk * len(self.speeds))

    @property
    def points_per_second(self) -> float:
        """Points this run computed per second of its wall time (NaN before any time passed)."""
        return self.points_run / self.elapsed if self.elapsed > 0 else float("nan")

    def map_due(self) -> bool:
        """True the first time :attr:`done` reaches another tenth of the chunks (short of all)."""
        decile = (10 * self.done) // max(self.spec.n_chunks, 1)
        if decile > self._decile and self.done < self.spec.n_chunks:
            self._decile = decile
            return True
        return False

    def scatter_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Sampled surveys: the mapped designs in the unit square, and which of them are known.

        Returns
        -------
        (positions, have) : ``(N, 2)`` float64 and ``(len(maps[c]),)`` bool
            x = (p - p.min) / (p.max - p.min), y = 1 - (q - q.min) / (q.max - q.min) (q upwards)
            of the designs where ``have``.
        """
        p, q = self.axes
        ax = {a.name: a for a in self.spec.parameters}
        x = (self.scatter_values[p] - ax[p].min) / (ax[p].max - ax[p].min)
        y = 1.0 - (self.scatter_values[q] - ax[q].min) / (ax[q].max - ax[q].min)
        have = np.isfinite(x) & np.isfinite(y)
        return np.stack([x[have], y[have]], axis=-1), have

    # -- helpers -----------------------------------------------------------------------
    def _add_to_map(self, lo: int, n: int, rows) -> None:
        spec = self.spec
        if self.grid:
            ia, ib = self.axis_index
            multi = np.unravel_index(np.arange(lo, lo + n), spec.grid_shape)
            keep = np.ones(n, bool)
            for a, idx in enumerate(multi):
                if a not in (ia, ib):
                    keep &= idx == 0
            if not keep.any():
                return
            nb = next(iter(self.maps.values())).shape[0]
            r, col = nb - 1 - multi[ib][keep], multi[ia][keep]
            for c in self.controls:
                self.maps[c][r, col] = rows[paths.point_class(c)][keep]
            return
        hi = min(lo + n, MAX_SCATTER)
        if hi <= lo:
            return
        for c in self.controls:
            self.maps[c][lo:hi] = rows[paths.point_class(c)][: hi - lo]
        for p in self.axes:
            self.scatter_values[p][lo:hi] = rows[paths.parameter(p)][: hi - lo]

    def _locus(self, i: int, source, j: int) -> Locus:
        """The locus of design ``i`` at row ``j`` of ``source`` (a chunk's rows or an h5py file)."""
        self.loci_done.add(i)
        valid = int(source[paths.valid][j])
        if valid != 0:
            return Locus(i, valid, {}, {})
        eigenvalues, extent = {}, {}
        for c in self.controls:
            path = paths.eigenvalues(c)
            if path in source:
                lam = np.asarray(source[path][j])
            else:
                values = {name: np.float64(source[paths.parameter(name)][j]) for name in self.model.parameter_names}
                lam = design_eigenvalues(self.spec.model, values, self.speeds, c, base=self.spec.base_name)
            eigenvalues[c] = lam
            finite = np.isfinite(lam)
            if finite.any():
                ext = self._extent[c]  # grown over the designs
                ext[0] = min(ext[0], lam.real[finite].min())
                ext[1] = max(ext[1], lam.real[finite].max())
                ext[2] = max(ext[2], np.abs(lam.imag[finite]).max())
                extent[c] = (1.05 * ext[0], 1.05 * max(ext[1], 1.0), 1.05 * max(ext[2], 1.0))
        return Locus(i, valid, eigenvalues, extent)


def design_eigenvalues(model: str, values: dict, speeds, control: str, *, base: str | None = None) -> np.ndarray:
    """Eigenvalues (1/s) of one design over a speed grid, as the survey would store them.

    Used for the root loci when a survey does not store eigenvalues; meant for a few designs.

    Parameters
    ----------
    model : str or jaxmoto.LinearModel
        The survey's model: a built-in name, an import path or the model (:func:`jaxmoto.survey.registry.get_model`).
    values : dict of str to float
        Parameter values of the design (every parameter, or overrides of the base set).
    speeds : array of float
        Forward speeds, m/s.
    control : str
        A control of the model (``"fixed"``/``"free"``; the Whipple model has ``"free"`` only).
    base : str, optional
        Name of the base parameter set that ``values`` override (default: the model's).

    Returns
    -------
    numpy.ndarray
        ``(len(speeds), n_states)`` complex128, each row sorted by decreasing real part.
    """
    import jax.numpy as jnp

    from ..core.modes import host_eigenvalues, state_matrix_sweep
    from ..survey.registry import get_model

    info = get_model(model)
    p = info.base_sets[base or info.default_base](**values)
    speeds = jnp.asarray(np.asarray(speeds, dtype=np.float64))
    # The survey's own route for any model: its state matrices, then NumPy's eigvals on the host.
    return host_eigenvalues(np.asarray(state_matrix_sweep(info, p, speeds, control)))
