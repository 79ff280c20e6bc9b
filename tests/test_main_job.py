"""The main job regenerates every figure and prints the key numbers."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow  # the full job (~2 min of compiling); the fast tier runs a survey script end to end below
def test_main_job_writes_figures_3_to_15_and_prints_the_table(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "surveys" / "yeh_chen_1990.py"), "--out", str(tmp_path)],
                         check=True, capture_output=True, text=True)  # fmt: skip
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert [n[:5] for n in pngs] == [f"fig{k:02d}" for k in range(3, 16)]
    assert all((tmp_path / n).stat().st_size > 10_000 for n in pngs)
    assert (tmp_path / "summary.json").exists()
    keys = ("U_c (fixed", "U_c' (free", "U_c'' (free", "stable range", "r2/r1", "ratio zero", "strategy case",
            "boundary ending the stable range", "boundary above U_c'", "beyond what the paper reports")  # fmt: skip
    for key in keys:
        assert key in out.stdout
    # What it reports is what the library computes for Table 1 (the paper's numbers themselves
    # are pinned, with their tolerances, in test_paper.py).
    import json

    import jaxmoto

    summary = json.loads((tmp_path / "summary.json").read_text())
    P = jaxmoto.weir_125cc()
    crit = jaxmoto.critical_speeds(P)
    assert summary["U_c (fixed, eq 10) [m/s]"] == pytest.approx(crit["fixed"], rel=1e-12)
    assert summary["U_c' (free divergence, eq 20) [m/s]"] == pytest.approx(crit["free_divergence"], rel=1e-12)
    assert summary["U_c'' (free oscillatory) [m/s]"] == pytest.approx(crit["free_oscillatory"], abs=1e-9)
    free_range = summary["free-control stable range [m/s]"]
    np.testing.assert_allclose(free_range, jaxmoto.stable_intervals(P, "free"), atol=1e-9)
    assert summary["roll-response ratio zero at [m/s]"] == pytest.approx(
        jaxmoto.yeh_chen.roll_ratio_zero_speed(P), rel=1e-12
    )
    assert summary["strategy case (section 4.5)"] == jaxmoto.yeh_chen.strategy_case(P) == "A"


def test_rows_beyond_the_paper_against_lapack_and_brentq():
    """The boundaries above the paper's range (fixed 54.14, free 50.53 m/s) against an
    independent route: NumPy (LAPACK) eigenvalues of the state matrix, brentq on the largest real
    part of the complex eigenvalues, and the eigenvector of the crossing pair read directly."""
    import importlib.util

    from scipy.optimize import brentq

    import jaxmoto

    spec = importlib.util.spec_from_file_location("yeh_chen_1990", ROOT / "surveys" / "yeh_chen_1990.py")
    job = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(job)
    p = jaxmoto.weir_125cc()
    table = job.summary(p)

    def eig(U, control):
        return np.linalg.eig(np.asarray(jaxmoto.state_matrix(p, U, control)))

    def max_re_complex(U, control):
        w = eig(U, control)[0]
        return w.real[np.abs(w.imag) > 1e-6].max()

    for control, key, lo, hi in [("fixed", "fixed-control boundary ending the stable range", 40.0, 60.0),
                                 ("free", "free-control boundary above U_c'", 45.0, 58.0)]:  # fmt: skip
        U = brentq(max_re_complex, lo, hi, args=(control,), xtol=1e-12)
        assert table[f"{key} [m/s]"] == pytest.approx(U, abs=1e-6)
        w, V = eig(U, control)
        k = int(np.argmax(np.where(np.abs(w.imag) > 1e-6, w.real, -np.inf)))
        hz = abs(w[k].imag) / (2 * np.pi)
        vec = np.abs(V[:, k])
        text = table[f"{key}: kind, mode"]
        assert text.startswith("oscillatory, destabilising") and f"at {hz:.3g} Hz" in text
        if control == "fixed":
            # Steer locked: roll is the largest angle, with yaw (r/|lambda|) and sideslip (v/U).
            assert vec[2] > max(vec[1] / abs(w[k]), vec[0] / U)
            assert "roll-yaw oscillation" in text and text.endswith("above it: oscillatory")
            assert hz == pytest.approx(2.38, abs=0.005)
        else:
            # Steer angle dominates roll: wobble; the capsize divergence persists, hence "both".
            assert vec[4] > 3 * vec[2]
            assert "wobble" in text and text.endswith("above it: both")
            assert hz == pytest.approx(7.50, abs=0.005)
        # Stable below (fixed) / only the capsize root unstable below (free); one more pair above.
        for side, n_cplx in ((U - 0.05, 0), (U + 0.05, 2)):
            wv = eig(side, control)[0]
            assert np.sum((wv.real > 0) & (np.abs(wv.imag) > 1e-6)) == n_cplx


# The survey scripts (a)-(d) at their --quick size: each must run end to end and its result must
# carry the same critical speeds as the single-point API (or, for the Whipple benchmark, the
# published ones of Meijaard et al. 2007 to 1e-8, the tolerance of issue 3).
SURVEY_SCRIPTS = ["paper_design", "rake_trail", "sobol_design_space", "whipple_benchmark"]


# The fast tier runs the Whipple script (the quickest to compile) besides the main job above; the
# three Yeh & Chen scripts, each a fresh process compiling its own survey kernel, run in the slow tier.
@pytest.mark.parametrize("name", [n if n == "whipple_benchmark" else pytest.param(n, marks=pytest.mark.slow)
                                  for n in SURVEY_SCRIPTS])  # fmt: skip
def test_survey_script_writes_hdf5_rrd_and_figures(name, tmp_path):
    import json

    import jaxmoto

    subprocess.run([sys.executable, str(ROOT / "surveys" / f"{name}.py"), "--quick", "--workers", "1",
                    "--out-dir", str(tmp_path)], check=True, capture_output=True, text=True)  # fmt: skip
    assert (tmp_path / f"{name}.h5").exists() and (tmp_path / f"{name}.rrd").stat().st_size > 0
    assert any(p.stat().st_size > 10_000 for p in tmp_path.glob("*.png"))
    result = jaxmoto.open_survey(tmp_path / f"{name}.h5")
    assert result.complete.all()
    summary = json.loads((tmp_path / "summary.json").read_text())
    if name == "whipple_benchmark":
        speeds = summary["critical_speeds"]
        assert abs(speeds["weave"]["min"] - 4.29238253634111) < 1e-8
        assert abs(speeds["capsize"]["min"] - 6.02426201538837) < 1e-8
    else:
        # First design of the file against the single-point API (root finder tolerance 1e-6 m/s).
        p = jaxmoto.weir_125cc(**{n: float(result.designs[n][0]) for n in jaxmoto.yeh_chen.params.PARAMETER_NAMES})
        want = jaxmoto.critical_speeds(p, speed_range=tuple(summary["speed_range"]))
        for key, value in want.items():
            got = float(result.designs["critical_speed"][key][0])
            assert (np.isnan(got) and np.isnan(value)) or abs(got - value) < 1e-6, key
