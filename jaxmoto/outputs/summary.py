"""What ``python -m jaxmoto inspect`` reports of a survey file (:func:`summarise`)."""

from __future__ import annotations

import json
import os

__all__ = ["summarise"]


def summarise(path, result=None) -> dict:
    """Sizes, class fractions, critical-speed and stable-width ranges of a survey file (``inspect``).

    Designs of chunks not yet computed (an interrupted run) count as "not computed" everywhere:
    validity, strategy cases and critical speeds are over computed designs only, stable widths
    (``"stable_widths"``, schema >= 5: {control: designs with a stable interval, min / median / max
    m/s}) over valid computed designs; ``"base"`` has the base design's stable widths from schema 5.
    ``result``: the file's :class:`jaxmoto.outputs.reader.SurveyResult` if the caller has read it already.
    """
    import numpy as np

    from .reader import open_survey
    from .schema import CLASS_CODES, STRATEGY_CODES, invalid_counts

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
    if "base_design" in a:  # schema 2: the baseline that per-design results compare against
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
    # schema >= 5: over valid computed designs (0 where a control has no stable interval)
    for c, v in r.designs.get("stable_width", {}).items():
        w = v[computed][valid == 0]
        out.setdefault("stable_widths", {})[c] = {
            "stable_somewhere": f"{int(np.sum(w > 0))}/{w.size}",
            **({"min": float(w.min()), "median": float(np.median(w)), "max": float(w.max())} if w.size else {}),
        }
    if "strategy_case" in r.designs:
        u, n = np.unique(r.designs["strategy_case"][computed], return_counts=True)
        out["strategy_cases"] = {STRATEGY_CODES[int(k)]: int(c) for k, c in zip(u, n, strict=True)}
        if D > out["computed_designs"]:
            out["strategy_cases"]["not computed"] = D - out["computed_designs"]
    return out
