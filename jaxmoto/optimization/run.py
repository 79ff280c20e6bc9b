"""``jaxmoto.optimize(spec)``: inverse design over the spec's parameter box, by many vmapped gradient runs.

The objective (``[objective]``, :mod:`jaxmoto.survey.objective`) is a per-design quantity of the
survey kernel -- a critical speed or the widest stable speed interval -- maximised, minimised or
brought to a target, subject to the model's validity and the constraints.  The method:

1. **Starts.**  The designs of the spec's ``[sampling]`` (any method; only range axes) are evaluated
   by the kernel; the ``starts`` best *feasible* ones (valid, every quantity of the objective and
   constraints defined, constraints satisfied) start the gradient runs.  If fewer are feasible the
   runs are filled with the valid designs closest to feasibility (smallest total violation), so
   the penalty can pull them in; none valid at all is an :class:`OptimizeError`.
2. **Descent.**  Every run takes ``iterations`` projected Adam steps (``optax.scale_by_adam``; step
   ``learning_rate`` x a cosine decay to 1 % of it, in unit coordinates: a fraction of each
   parameter's range), all runs at once in one vmapped, jit-compiled evaluation of the quantities
   and their Jacobians (:mod:`.kernels`), each step projected back onto the box; each run's
   gradient is scaled to unit length before Adam sees it (so the penalty's growing weight shapes
   the direction of a step, not Adam's scale for the steps after it).  The loss, in
   units of the speed range ``S = speeds.stop - speeds.start`` (1 for ``distance_to_base``), is
   ``-q/S`` (max), ``q/S`` (min) or ``((q - target)/S)^2`` (target), plus ``mu`` times the sum of
   the constraint violations ``max(0, -slack/S)`` (an exact L1 penalty), ``mu`` growing
   geometrically from 1 to 1000 over the run.  A step to a design where the loss or its gradient
   is not finite (an invalid design, or a quantity that ceases to exist: a critical speed leaving
   the speed range) is taken back and retried from the last good design at half the length, so no
   NaN ever enters the optimiser's state.  The objective is only piecewise smooth (stable
   intervals appear, merge and vanish), which is why many runs start from many designs.
3. **Best designs.**  Each run keeps the best feasible design it visited (by the kernel's
   quantities, constraints satisfied exactly).  The ``top`` best distinct ones are re-evaluated by
   the independent route (:mod:`.independent`: LAPACK eigenvalues of the state matrices and brentq)
   and *verified* when every quantity of the objective and constraints agrees within
   :data:`~jaxmoto.optimize.independent.ATOL` and the constraints hold by the independent values
   (to the same tolerance).  ``best`` is the best verified design; if none is verified,
   :class:`OptimizeError` (the optimum is refused rather than reported).

The history records, per evaluation (0: the starts), the best feasible objective value so far, the
number of runs at a feasible design and the penalty weight.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._checks import require_x64
from ..survey.objective import DISTANCE
from ..survey.progress import reporter
from ..survey.sampling import design_values
from ..survey.spec import SurveySpec
from ..survey.spec_schema import SpecError
from .independent import ATOL, agree, independent_quantities, route_grid
from .kernels import adam_init, adam_update, batch_quantities
from .result import Design, OptimizeError, OptimizeResult

__all__ = ["PENALTY", "Design", "OptimizeError", "OptimizeResult", "optimize"]  # the result's names too


#: Penalty weight ``mu`` at the first and the last step (geometric in between).
PENALTY = (1.0, 1000.0)

#: The learning rate decays (cosine) to this fraction of ``learning_rate``.
FINAL_LR_FRACTION = 0.01


class _Problem:
    """The spec's box, base design and grids, and the compiled evaluation of a batch of designs."""

    def __init__(self, spec: SurveySpec):
        self.spec, self.model, self.obj = spec, spec.model_info, spec.objective
        self.varied = spec.varied
        self.lo = np.array([a.min for a in spec.parameters], dtype=np.float64)
        self.hi = np.array([a.max for a in spec.parameters], dtype=np.float64)
        self.base = spec.base_params()
        self.base_jnp = jax.tree_util.tree_map(jnp.float64, self.base)
        x0 = np.array([float(self.model.as_dict(self.base)[n]) for n in self.varied])
        self.x0, self.dscale = x0, np.where(x0 != 0, np.abs(x0), self.hi - self.lo)
        self.speeds = jnp.asarray(spec.speed_grid())
        span = spec.speeds.stop - spec.speeds.start
        self.scale = {n: (1.0 if n == DISTANCE else span) for n in self.obj.quantities}

    def evaluate(self, u: np.ndarray):
        """``(q, jac)`` of a batch ``u`` (``(B, d)`` unit coordinates), NumPy, with ``distance_to_base``."""
        q, jac = batch_quantities(jnp.asarray(u), jnp.asarray(self.lo), jnp.asarray(self.hi), self.base_jnp,
                                  self.speeds, model=self.model, varied=self.varied,
                                  consistent_fields=tuple(self.spec.consistent))  # fmt: skip
        q = {k: np.asarray(v) for k, v in q.items()}
        jac = {k: np.asarray(v) for k, v in jac.items()}
        rel = (self.lo + u * (self.hi - self.lo) - self.x0) / self.dscale
        d = np.sqrt(np.sum(rel**2, axis=1))
        q[DISTANCE] = d
        jac[DISTANCE] = rel * ((self.hi - self.lo) / self.dscale) / np.where(d > 0, d, 1.0)[:, None]
        return q, jac

    def values(self, u_row) -> dict:
        return {n: float(self.lo[i] + u_row[i] * (self.hi[i] - self.lo[i])) for i, n in enumerate(self.varied)}

    def assess(self, q: dict, jac: dict | None = None, mu: float = 1.0):
        """``(score, feasible, finite, violation, loss, grad)`` per design (grad ``None`` without ``jac``)."""
        obj = self.obj
        valid = np.all([np.isfinite(v) for k, v in q.items() if k.startswith("stable_width/")], axis=0)
        finite = valid & np.all([np.isfinite(q[n]) for n in obj.quantities], axis=0)
        s = self.scale[obj.quantity]
        x = q[obj.quantity]
        score = np.asarray(obj.score(x), dtype=np.float64)
        if obj.mode == "target":
            loss = ((x - obj.target) / s) ** 2
        else:
            loss = (-x if obj.mode == "max" else x) / s
        grad = None
        if jac is not None:
            J = jac[obj.quantity]
            grad = (2 * (x - obj.target)[:, None] / s**2 * J) if obj.mode == "target" else (
                (-J if obj.mode == "max" else J) / s)  # fmt: skip
        violation = np.zeros_like(x)
        for c in obj.constraints:
            sc = self.scale[c.lhs]
            slack = c.slack(q)
            bad = slack < 0
            violation = violation + np.where(bad, -slack / sc, 0.0)
            if jac is not None:
                dslack = c.dslack(jac)
                grad = grad + mu * np.where(bad[:, None], -dslack / sc, 0.0)
        loss = loss + mu * violation
        feasible = finite & (violation == 0)
        return score, feasible, finite, violation, loss, grad


def _pick_starts(problem: _Problem, n_starts: int):
    """Unit coordinates of the starts: the best feasible sampled designs, then the least violating."""
    spec = problem.spec
    n = spec.n_designs
    values = design_values(spec, 0, n)
    u_all = np.stack([(values[a] - problem.lo[i]) / (problem.hi[i] - problem.lo[i])
                      for i, a in enumerate(problem.varied)], axis=1)  # fmt: skip
    scores, feasible, finite, violation = (np.empty(n), np.empty(n, bool), np.empty(n, bool), np.empty(n))
    for lo in range(0, n, n_starts):  # the batch shape of the descent: one compiled program for both
        block = u_all[lo : lo + n_starts]
        pad = np.concatenate([block, np.repeat(block[-1:], n_starts - len(block), axis=0)])
        s, f, fin, v, _, _ = problem.assess(problem.evaluate(pad)[0])
        k = len(block)
        scores[lo : lo + k], feasible[lo : lo + k], finite[lo : lo + k], violation[lo : lo + k] = (
            s[:k], f[:k], fin[:k], v[:k])  # fmt: skip
    order = list(np.flatnonzero(feasible)[np.argsort(-scores[feasible], kind="stable")])
    rest = np.flatnonzero(finite & ~feasible)
    order += list(rest[np.argsort(violation[rest], kind="stable")])
    if not order:
        raise OptimizeError(f"none of the {n} designs of [sampling] is valid with every quantity of the objective "
                            f"and constraints defined ({', '.join(problem.obj.quantities)}); change the "
                            "parameter ranges, the speed range or the sampling")  # fmt: skip
    chosen = [order[i % len(order)] for i in range(n_starts)]  # too few candidates: runs repeat
    return u_all[chosen], n, int(feasible.sum())


def _select_rows(ok, new, old):
    """Per run: ``new`` where ``ok``, else ``old`` (leaves with a leading run axis; scalars: ``new``)."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(ok.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)
                                  if a.ndim else a, new, old)  # fmt: skip


def optimize(spec, out=None, *, overwrite: bool = False, stream=None, progress=False) -> OptimizeResult:
    """Maximise, minimise or target the spec's ``[objective]`` over its ``[parameters]`` ranges.

    Parameters
    ----------
    spec : SurveySpec or path
        A survey definition with an ``[objective]`` table (a TOML path is read with
        :meth:`SurveySpec.from_toml`).  ``[sampling]`` gives the candidate starting designs,
        ``[speeds]`` the speed range of every quantity (and the independent check's grid).
    out : str or Path, optional
        Write the result there (the optimisation file, :class:`.store.OptimisationFile`); an
        existing file is refused before anything is computed unless ``overwrite``.
    overwrite : bool
        Replace an existing ``out``.
    stream : sink, optional
        Receives the convergence (:mod:`jaxmoto.outputs.sinks`: ``start``, ``log_iteration``
        after every evaluation, ``finish`` with the result, ``close``); e.g.
        :class:`jaxmoto.optimization.stream.OptimizeStream`.
    progress : bool or reporter
        A progress bar over the iterations on stderr; or the reporter to show it with
        (:class:`jaxmoto.survey.progress.Progress`, the survey's too).

    Returns
    -------
    OptimizeResult

    Raises
    ------
    SpecError
        Without an ``[objective]`` table.
    OptimizeError
        When no design can be reported (see the module docstring).
    """
    require_x64()
    if isinstance(spec, (str, Path)):
        spec = SurveySpec.from_toml(spec)
    if not isinstance(spec, SurveySpec):
        raise TypeError(f"spec must be a jaxmoto.SurveySpec or a TOML definition's path, got {type(spec).__name__}")
    if spec.objective is None:
        raise SpecError("objective: the spec has no [objective] table: say which quantity to optimise")
    shown = reporter(progress)
    out = Path(out) if out is not None else None
    sinks = [] if stream is None else [stream]
    if out is not None:
        from .store import OptimisationFile  # h5py only where a file is written

        sinks.insert(0, OptimisationFile(out, overwrite=overwrite))
    try:
        for sink in sinks:  # the file first: an existing one is refused before a rerun sink opens
            sink.start(spec, out)
        result = _optimize(spec, sinks, shown)
        for sink in sinks:
            sink.finish(result)
    finally:
        if shown is not None:
            shown.end()  # idempotent
        for sink in sinks:
            sink.close()  # idempotent: after finish() it does nothing
    return result


def _optimize(spec: SurveySpec, sinks: list, shown) -> OptimizeResult:
    """:func:`optimize`'s method (the module docstring), reporting to ``sinks`` and ``shown``."""
    obj = spec.objective
    problem = _Problem(spec)
    K, N = obj.starts, obj.iterations
    t0 = time.perf_counter()
    u, n_sampled, n_feasible = _pick_starts(problem, K)
    starts = {n: problem.lo[i] + u[:, i] * (problem.hi[i] - problem.lo[i]) for i, n in enumerate(problem.varied)}
    t1 = time.perf_counter()
    lr = optax.cosine_decay_schedule(obj.learning_rate, max(N, 1), alpha=FINAL_LR_FRACTION)
    state = state_good = adam_init(jnp.asarray(u))
    u_good, g_good = u.copy(), np.zeros_like(u)
    step = np.ones(K)
    best_score, best_u = np.full(K, -np.inf), u.copy()
    best_q = [None] * K
    hist = {
        k: np.full(N + 1, np.nan)
        for k in ("value", "feasible_runs", "penalty", "learning_rate", "seconds", "rejected_steps")
    }
    if shown is not None:
        shown.begin(N + 1, desc=f"optimize {spec.name}", unit="it")
    for i in range(N + 1):
        mu = PENALTY[0] * (PENALTY[1] / PENALTY[0]) ** (i / max(N, 1))
        q, jac = problem.evaluate(u)
        score, feasible, _, _, loss, grad = problem.assess(q, jac, mu)
        ok = np.isfinite(loss) & np.all(np.isfinite(grad), axis=1)
        hist["rejected_steps"][i] = np.sum(~ok)
        # Unit gradients: Adam's second moment then sees steps of one size whether the penalty (its
        # weight up to 1000) or the objective drives them, so that a run back on the feasible side
        # is not left with the tiny steps a penalty-dominated moment would give it.
        norm = np.linalg.norm(np.where(ok[:, None], grad, 0.0), axis=1)
        grad = np.where((norm > 0)[:, None], grad / np.where(norm > 0, norm, 1.0)[:, None], 0.0)
        better = feasible & (score > best_score)
        for k in np.flatnonzero(better):
            best_score[k], best_u[k] = score[k], u[k].copy()
            best_q[k] = {n: float(v[k]) for n, v in q.items()}
        top = int(np.argmax(best_score))
        hist["value"][i] = best_q[top][obj.quantity] if np.isfinite(best_score[top]) else np.nan
        hist["feasible_runs"][i], hist["penalty"][i] = feasible.sum(), mu
        hist["learning_rate"][i] = float(lr(i))
        hist["seconds"][i] = time.perf_counter() - t0
        for sink in sinks:
            sink.log_iteration(i, float(hist["value"][i]), int(feasible.sum()), q[obj.quantity], feasible)
        if shown is not None:
            shown.advance(1)
        if i == N:
            break
        # A step into a non-finite design is taken back and retried at half the length.
        u_good = np.where(ok[:, None], u, u_good)
        g_good = np.where(ok[:, None], grad, g_good)
        state_good = _select_rows(jnp.asarray(ok), state, state_good)
        step = np.where(ok, step, 0.5 * step)
        direction, state = adam_update(jnp.asarray(g_good), state_good)
        u = np.clip(u_good - float(lr(i)) * step[:, None] * np.asarray(direction), 0.0, 1.0)
    if shown is not None:
        shown.end()
    if obj.mode == "target":
        _polish_target(problem, best_u, best_score, best_q)
        hist["value"][-1] = best_q[int(np.argmax(best_score))][obj.quantity]
        hist["seconds"][-1] = time.perf_counter() - t0
    t2 = time.perf_counter()
    found = [k for k in np.argsort(-best_score, kind="stable") if np.isfinite(best_score[k])]
    if not found:
        raise OptimizeError(f"no feasible design found ({obj.describe()}): {n_feasible} of {n_sampled} sampled "
                            "designs were feasible and no gradient run reached one")  # fmt: skip
    designs, seen = [], []
    grid = route_grid(spec)
    for k in found:
        if any(np.max(np.abs(best_u[k] - s)) < 1e-9 for s in seen):
            continue
        seen.append(best_u[k])
        designs.append(_check(problem, best_u[k], best_q[k], grid))
        if len(designs) == obj.top:
            break
    t3 = time.perf_counter()
    best = next((d for d in designs if d.verified), None)
    if best is None:
        d = designs[0]
        raise OptimizeError(f"the independent route does not confirm any of the {len(designs)} best designs; the "
                            f"best: {d.note}")  # fmt: skip
    return OptimizeResult(spec=spec, best=dict(best.values), value=best.value,
                          independent_value=best.independent.get(obj.quantity, best.value), top=tuple(designs),
                          history=hist, starts=starts, n_sampled=n_sampled, n_sampled_feasible=n_feasible,
                          seconds={"sampling": t1 - t0, "descent": t2 - t1, "check": t3 - t2})  # fmt: skip


#: Gauss-Newton steps that polish each run's best design onto the target (target mode).
POLISH_STEPS = 8


def _polish_target(problem: _Problem, best_u, best_score, best_q) -> None:
    """Target mode: from each run's best design, minimum-norm Newton steps onto the level set
    ``q = target`` (``u -= (q - target) J / |J|^2``, projected on the box), all runs in one batch; a
    step is kept where the design stays feasible and ``|q - target|`` shrinks.  Adam's steps
    shrink with the gradient of the squared miss, so its runs stop short of the level set; these
    steps converge quadratically from there (updates ``best_*`` in place)."""
    obj = problem.obj
    u = best_u.copy()
    for i in range(POLISH_STEPS):
        q, jac = problem.evaluate(u)
        score, feasible = problem.assess(q)[:2]
        improved = feasible & (score > best_score)
        for k in np.flatnonzero(improved):
            best_score[k], best_u[k] = score[k], u[k].copy()
            best_q[k] = {n: float(v[k]) for n, v in q.items()}
        J = jac[obj.quantity]
        norm = np.sum(J**2, axis=1)
        miss = q[obj.quantity] - obj.target
        ok = np.isfinite(miss) & (norm > 0) & np.all(np.isfinite(J), axis=1)
        newton = np.clip(u - np.where(ok[:, None], miss[:, None] * J / np.where(ok, norm, 1.0)[:, None], 0.0), 0, 1)
        # From a design that improved (or the run's best itself, first) take the Newton step; else
        # go back half way towards the best.
        take = (improved | (i == 0)) & ok & np.isfinite(best_score)
        u = np.where(take[:, None], newton, best_u + 0.5 * (u - best_u))


def _check(problem: _Problem, u_row, q: dict, grid) -> Design:
    """Re-evaluate one design by the independent route and compare (module docstring, step 3)."""
    obj, model = problem.obj, problem.model
    values = problem.values(u_row)
    p = model.replace(problem.base, values, tuple(problem.spec.consistent))
    ind = independent_quantities(model, p, grid)
    ind[DISTANCE] = q[DISTANCE]  # an explicit function of the parameters: nothing to compare it with
    notes = []
    for n in obj.quantities:
        if n != DISTANCE and not agree(q[n], ind[n]):
            notes.append(f"{n}: kernel {q[n]!r}, independent route {ind[n]!r} m/s (tolerance {ATOL:g})")
    for c in obj.constraints:
        slack = c.slack(ind)
        if not (slack >= -ATOL):
            notes.append(f"constraint {c} fails by the independent route (slack {slack:.3g})")
    feasible = all(c.slack(q) >= 0 for c in obj.constraints) and all(math.isfinite(q[n]) for n in obj.quantities)
    quantities = {n: float(q[n]) for n in q}
    independent = {n: float(v) for n, v in ind.items() if not isinstance(v, dict)}
    return Design(values=values, quantities=quantities, independent=independent, value=float(q[obj.quantity]),
                  feasible=feasible, verified=not notes and feasible, stable_intervals=ind["stable_intervals"],
                  note="; ".join(notes))  # fmt: skip
