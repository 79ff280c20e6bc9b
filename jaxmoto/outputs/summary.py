"""What ``python -m jaxmoto inspect`` reports of a survey file (:func:`summarise`)."""

from __future__ import annotations

import json
import os

__all__ = ["format_optimisation", "format_summary", "summarise"]


def summarise(path, result=None) -> dict:
    """Sizes, class fractions, critical-speed and stable-width ranges of a survey file (``inspect``).

    Designs of chunks not yet computed (an interrupted run) count as "not computed" everywhere:
    validity, strategy cases and critical speeds are over computed designs only, stable widths
    (``"stable_widths"``: {control: designs with a stable interval, min / median / max m/s}) over
    valid computed designs; ``"base"``: the base design's results, where the file holds them.
    ``result``: the file's :class:`jaxmoto.outputs.reader.SurveyResult` if the caller has read it already.
    """
    import numpy as np

    from .reader import open_survey
    from .schema import CLASS_CODES, invalid_counts, paths

    r = open_survey(path) if result is None else result
    a = r.attrs
    D = int(a["n_designs"])
    computed = np.repeat(r.complete, int(a["chunk_size"]))[:D]
    valid = r.designs["valid"][computed]
    out = {
        "file": str(path),
        "bytes": os.path.getsize(path),
        "stage": a["stage"],
        "model": a["model"],
        "survey": json.loads(a["survey"])["name"],
        "designs": D,
        "speeds": int(a["n_speeds"]),
        "points": D * int(a["n_speeds"]),
        "chunks_complete": f"{int(r.complete.sum())}/{r.complete.size}",
        "computed_designs": int(computed.sum()),
        "valid_designs": int(np.sum(valid == 0)),
        "invalid_designs": invalid_counts(valid),
        "speed_range": [float(r.points["speed"][0]), float(r.points["speed"][-1])],
        "class_fractions": {},
        "critical_speeds": {},
    }
    if "base_design" in a:  # the baseline that per-design results compare against (run_survey writes it)
        out["base"] = {"set": json.loads(a["survey"]).get("base"), **json.loads(a["base_results"])}
    for c, cls in r.points["class"].items():
        counts = {CLASS_CODES[int(k)]: int(n) for k, n in zip(*np.unique(cls, return_counts=True), strict=True)}
        out["class_fractions"][c] = {k: round(n / cls.size, 6) for k, n in counts.items()}
    for name, v in r.designs.get("critical_speed", {}).items():
        fin = v[computed][np.isfinite(v[computed])]
        out["critical_speeds"][name] = {
            "exists": f"{fin.size}/{out['computed_designs']}",
            **({"min": float(fin.min()), "median": float(np.median(fin)), "max": float(fin.max())} if fin.size else {}),
        }
    # over valid computed designs (0 where a control has no stable interval)
    for c, v in r.designs.get("stable_width", {}).items():
        w = v[computed][valid == 0]
        out.setdefault("stable_widths", {})[c] = {
            "stable_somewhere": f"{int(np.sum(w > 0))}/{w.size}",
            **({"min": float(w.min()), "median": float(np.median(w)), "max": float(w.max())} if w.size else {}),
        }
    for name in _design_outputs(r):  # the model's categorical outputs (Yeh & Chen: strategy_case)
        codes = {int(k): v for k, v in json.loads(r.variable_attrs[paths.design_output(name)]["codes"]).items()}
        u, n = np.unique(r.designs[name][computed], return_counts=True)
        out[f"{name}s"] = {codes[int(k)]: int(c) for k, c in zip(u, n, strict=True)}
        if D > out["computed_designs"]:
            out[f"{name}s"]["not computed"] = D - out["computed_designs"]
    return out


#: Keys of :func:`summarise`'s dict that are not the counts of a model's categorical output.
_SUMMARY_KEYS = ("file", "bytes", "stage", "model", "survey", "designs", "speeds", "points", "chunks_complete",
                 "computed_designs", "valid_designs", "invalid_designs", "speed_range", "class_fractions",
                 "critical_speeds", "base", "stable_widths")  # fmt: skip


#: Keys of the base design's results that are not a model's categorical output.
_BASE_KEYS = ("set", "design", "valid", "critical_speed", "stable_intervals", "stable_width")


def _design_outputs(r) -> list[str]:
    """Names of the file's per-design categorical outputs: ``/designs/<name>`` datasets with a code
    table, other than ``valid`` (the file describes itself: no model needed to read it)."""
    from .schema import paths

    attrs = r.variable_attrs
    return [k for k, v in r.designs.items()
            if k != "valid" and not isinstance(v, dict)
            and "codes" in attrs.get(paths.design_output(k), {})]  # fmt: skip


def format_summary(s: dict) -> str:
    """The text ``python -m jaxmoto inspect`` prints for a survey file's :func:`summarise`."""
    import shlex

    out = []
    out.append(f"{s['file']}: {s['survey']} ({s['model']}), {s['stage']}, {s['bytes'] / 1e6:.2f} MB")
    out.append(f"  {s['designs']:,} designs x {s['speeds']} speeds = {s['points']:,} points; "
               f"chunks complete {s['chunks_complete']}")  # fmt: skip
    if s["stage"] != "complete":
        out.append(f"  interrupted: {s['designs'] - s['computed_designs']:,} designs not computed; continue with "
                   f"python -m jaxmoto survey {s['survey']}.toml --out {shlex.quote(s['file'])} --resume "
                   f"(the definition of survey {s['survey']!r}, unchanged)")  # fmt: skip
    invalid = sum(s["invalid_designs"].values())
    reasons = ", ".join(f"{k.replace('_', ' ')} {v:,}" for k, v in s["invalid_designs"].items())
    out.append(f"  computed designs {s['computed_designs']:,}: valid {s['valid_designs']:,}, invalid {invalid:,}"
               + (f" ({reasons})" if reasons else ""))  # fmt: skip
    out.append(f"  speeds {s['speed_range'][0]:g}-{s['speed_range'][1]:g} m/s")
    if "base" in s:
        b = s["base"]
        crit = ", ".join(f"{k} {_speed(v)}" for k, v in b["critical_speed"].items())
        stable = "; ".join(f"{c} " + (", ".join(f"{lo:.4g}-{hi:.4g}" for lo, hi in iv) or "none")
                           for c, iv in b["stable_intervals"].items())  # fmt: skip
        case = "".join(f"; {k.replace('_', ' ')} {v}" for k, v in b.items() if k not in _BASE_KEYS)
        out.append(f"  base design ({b['set']}, overrides and consistent applied): critical speeds {crit} m/s; "
                   f"stable {stable} m/s{case}")  # fmt: skip
    for c, fr in s["class_fractions"].items():
        out.append(f"  class fractions ({c}): " + ", ".join(f"{k} {v:.4f}" for k, v in fr.items()))
    for name, d in s["critical_speeds"].items():
        rng = f", min {d['min']:.4g} / median {d['median']:.4g} / max {d['max']:.4g} m/s" if "min" in d else ""
        out.append(f"  critical speed {name}: exists for {d['exists']} computed designs{rng}")
    for key, counts in s.items():  # the counts of the model's categorical outputs: "<output>s"
        if key not in _SUMMARY_KEYS:
            out.append(f"  {key.replace('_', ' ')}: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    return "\n".join(out)


def format_optimisation(s: dict) -> str:
    """The text ``inspect`` prints for an optimisation file (:func:`jaxmoto.optimization.store.summarise_result`)."""
    out = []
    out.append(f"{s['file']}: optimisation of survey {s['survey']} ({s['model']}), {s['bytes'] / 1e6:.2f} MB")
    out.append(f"  objective: {s['objective']}")
    out.append(f"  best {s['quantity']} = {s['value']:.10g} (independent route {s['independent_value']:.10g}, "
               f"tolerance {s['tolerance']:g}); {s['n_sampled_feasible']:,} of {s['n_sampled']:,} sampled designs "
               "feasible")  # fmt: skip
    if "bounded_by" in s:
        out.append(f"  {s['bounded_by']}")
    out.append("  best design: " + ", ".join(f"{k} = {v:.6g}" for k, v in s["best"].items()))
    return "\n".join(out)


def _speed(v) -> str:
    return "none" if v is None else f"{v:.4g}"
