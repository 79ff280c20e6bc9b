"""``python -m jaxmoto analyze INPUT... [--speeds START:STOP:COUNT] [--at U,...] [--out DIR] [--json]
[--monte-carlo N] [--seed N]``: one or more designs analysed completely (:mod:`jaxmoto.survey.analyze`).

INPUT is a BicycleParameters file (``.txt`` benchmark or YAML), a TOML design or survey
definition, or a built-in parameter set (``weir_125cc``, ``meijaard_2007``).  For each design it
prints validity, the critical speeds (``value +/- sigma`` where the input has uncertainties), the
stable speed intervals per control and, at each ``--at`` speed, a mode table; ``--json`` prints
one JSON object instead; ``--out DIR`` also writes ``DIR/<name>/analysis.json`` and the figures
(:mod:`jaxmoto.outputs.design_figures`).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the ``analyze`` subcommand to the CLI's subparsers.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The CLI's subparsers.
    """
    a = sub.add_parser("analyze", help="analyse single designs: critical speeds, stable intervals, modes, figures")
    a.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="BicycleParameters file (.txt or YAML), TOML design or survey, or a built-in parameter "
                   "set (weir_125cc, meijaard_2007)")  # fmt: skip
    a.add_argument("--speeds", metavar="START:STOP:COUNT",
                   help="speeds searched for boundaries and drawn, m/s (default 0.5:10:200 for the Whipple "
                   "bicycle, 0.5:60:200 otherwise)")  # fmt: skip
    a.add_argument("--at", metavar="U,...", default="", help="speeds of the mode tables and Bode plots, m/s")
    a.add_argument("--out", type=Path, metavar="DIR", help="write DIR/<name>/analysis.json and the figures")
    a.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    a.add_argument("--monte-carlo", type=int, default=0, metavar="N",
                   help="check the first-order sigma on N Gaussian designs (inputs with uncertainties)")  # fmt: skip
    a.add_argument("--seed", type=int, default=0, help="seed of the --monte-carlo samples (default 0)")


def _speeds(text):
    if text is None:
        return None
    parts = text.split(":")
    try:
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except (IndexError, ValueError):
        raise ValueError(f"--speeds takes START:STOP:COUNT (m/s, m/s, an integer), got {text!r}") from None
    if len(parts) != 3 or not (0 <= start < stop and math.isfinite(stop)) or count < 2:
        raise ValueError(f"--speeds {text}: need 0 <= START < STOP and COUNT >= 2")
    return start, stop, count


def _at(text):
    try:
        at = [float(u) for u in text.split(",") if u.strip()]
    except ValueError:
        raise ValueError(f"--at takes comma-separated speeds in m/s, got {text!r}") from None
    if any(not (math.isfinite(u) and u >= 0) for u in at):
        raise ValueError(f"--at {text}: speeds must be finite and >= 0 m/s")
    return at


def _folder_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "design"


def run(args) -> int:
    """Run ``analyze`` for parsed arguments; returns the exit status (0; errors raise).

    Parameters
    ----------
    args : argparse.Namespace
        From :func:`add_parser`'s parser.
    """
    from .survey.analyze import analyze_design, default_speeds, load_design

    speeds, at = _speeds(args.speeds), _at(args.at)
    if args.monte_carlo < 0:
        raise ValueError(f"--monte-carlo must be >= 0, got {args.monte_carlo}")
    designs = [load_design(text) for text in args.inputs]
    reports = []
    for d in designs:
        grid = speeds or default_speeds(d.model)
        r = analyze_design(d, grid, at, monte_carlo=args.monte_carlo, seed=args.seed)
        reports.append(r)
        if args.out is not None:
            folder = args.out / _folder_name(d.name)
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "analysis.json").write_text(json.dumps(r, indent=1, allow_nan=False) + "\n")
            if r["valid"]:
                from .outputs.design_figures import write_design_figures
                from .survey.design_curves import design_curves

                write_design_figures(folder, d.name, design_curves(d, grid, at), r["critical_speeds"])
        if not args.json:
            print(_text(d, r, grid, args.monte_carlo))
    if args.json:
        print(json.dumps({"designs": reports}, allow_nan=False))  # strict JSON: a missing value is null
    return 0


def _fmt(u, s=None):
    if u is None:
        return "none"
    return f"{u:.4f} ± {s:.4f} m/s" if s is not None else f"{u:.4f} m/s"


def _text(design, r, grid, monte_carlo) -> str:
    lines = [f"{r['name']} ({r['source']}), model {r['model']}: " + ("valid" if r["valid"] else "INVALID")]
    if not r["valid"]:
        return "\n".join([*lines, f"  {r['validity']}"])
    docs = design.model.critical_speed_docs
    lines.append(f"  critical speeds ({grid[0]:g}-{grid[1]:g} m/s)"
                 + (", ± one standard deviation, first order:" if design.std else ":"))  # fmt: skip
    width = max(map(len, r["critical_speeds"]), default=0)
    for k, u in r["critical_speeds"].items():
        sigma = r["critical_speed_std"].get(k) if design.std else None
        lines.append(f"    {k:<{width}}  {_fmt(u, sigma):<24}  {docs.get(k, '')}")
    mc = r.get("monte_carlo")
    if mc:
        lines.append(f"  Monte Carlo check: {mc['n']} Gaussian designs, {mc['valid']} valid:")
        for k in r["critical_speeds"]:
            missing = f", {mc['missing'][k]} without it" if mc["missing"][k] else ""
            mean, std = (("-" if v is None else f"{v:.4f}") for v in (mc["mean"][k], mc["std"][k]))
            lines.append(f"    {k:<{width}}  mean {mean}, std {std} m/s{missing}")
    elif monte_carlo and not design.std:
        lines.append("  (no uncertainties in the input: no Monte Carlo check)")
    lines.append("  stable speed intervals:")
    for c, ivs in r["stable_intervals"].items():
        text = ", ".join(f"{a:.4f}-{b:.4f}" for a, b in ivs) or "none"
        lines.append(f"    {c}: {text} m/s")
    for U, rows in r["modes"].items():
        for c in dict.fromkeys(row["control"] for row in rows):
            lines.append(f"  modes at {U} m/s, {c} control:")
            lines.append(f"    {'mode':<20} {'eigenvalue (1/s)':>24} {'f (Hz)':>7} {'zeta':>7} {'t2 / t1/2 (s)':>14}"
                         "  eigenvector |x| ∠deg")  # fmt: skip
            for row in (x for x in rows if x["control"] == c):
                re_, im = row["eigenvalue"]
                t = (f"x2 {row['time_to_double']:.3g}" if row["time_to_double"] is not None
                     else f"/2 {row['time_to_halve']:.3g}" if row["time_to_halve"] is not None else "-")  # fmt: skip
                vec = " ".join(f"{st} {m:.3g}∠{ph:.0f}" for st, (m, ph) in row["eigenvector"].items())
                zeta = "-" if row["damping_ratio"] is None else f"{row['damping_ratio']:.3f}"
                lines.append(f"    {row['name'] or '-':<20} {re_:>11.4f} {im:+11.4f}i {row['frequency_hz']:>7.3f} "
                             f"{zeta:>7} {t:>14}  {vec}")  # fmt: skip
    return "\n".join(lines)

