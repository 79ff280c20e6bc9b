"""``python -m jaxmoto analyze`` and its computation (:mod:`jaxmoto.survey.analyze`): critical speeds
against BicycleParameters' own values, the first-order sigma against central finite differences of
critical speeds computed by an independent route (NumPy eigenvalues and brentq), the Monte Carlo
check, the inputs it reads, and the figures it writes."""

import json
import math
from pathlib import Path

import numpy_whipple
import pytest

import jaxmoto
from jaxmoto.cli import main
from jaxmoto.survey.analyze import analyze_design, load_design

BIKES = Path(__file__).resolve().parents[1] / "examples" / "bicycles"
PISTA = BIKES / "PistaBenchmark.txt"
#: BicycleParameters 1.5.2 (its matrices, NumPy eigenvalues, brentq): examples/bicycles/README.md.
PISTA_SPEEDS = {"weave": 3.674318265046, "capsize": 5.465248939612}


def _lapack_speeds(values, guess):
    """Weave and capsize speeds by the tests' own route (tests/numpy_whipple.py: the canonical
    matrices in first-order form, NumPy (LAPACK) eigenvalues, brentq on the largest real part of
    the complex (weave) and real (capsize) eigenvalues) in a 0.2 m/s bracket about ``guess``."""
    p = jaxmoto.whipple.WhippleParams(**values)
    return numpy_whipple.weave_and_capsize(p, {k: (guess[k] - 0.1, guess[k] + 0.1) for k in ("weave", "capsize")})


@pytest.fixture(scope="module")
def pista():
    d = load_design(str(PISTA))
    return d, analyze_design(d, at=[5.0], monte_carlo=400, seed=1)


def test_pista_critical_speeds_match_bicycleparameters(pista):
    _, r = pista
    assert r["valid"] and r["model"] == "whipple_meijaard_2007" and r["name"] == "Pista"
    for k, want in PISTA_SPEEDS.items():
        assert abs(r["critical_speeds"][k] - want) < 1e-9  # BicycleParameters printed to 1e-12
    assert r["stable_intervals"]["free"] == [[pytest.approx(PISTA_SPEEDS["weave"], abs=1e-9),
                                               pytest.approx(PISTA_SPEEDS["capsize"], abs=1e-9)]]  # fmt: skip


def test_first_order_sigma_matches_central_differences_of_an_independent_route(pista):
    d, r = pista
    values = d.model.as_dict(d.p)
    values = {k: float(v) for k, v in values.items()}
    guess = r["critical_speeds"]
    var = dict.fromkeys(guess, 0.0)
    for k, s in d.std.items():
        # Central differences with h = 1e-4 |p_k|: truncation ~ U''' h^2 ~ 1e-8 relative, brentq's
        # 1e-14 m/s over 2h ~ 1e-10 relative; each sigma term is then good to ~1e-6.
        h = 1e-4 * max(abs(values[k]), s)
        up = _lapack_speeds({**values, k: values[k] + h}, guess)
        down = _lapack_speeds({**values, k: values[k] - h}, guess)
        for name in var:
            var[name] += ((up[name] - down[name]) / (2 * h) * s) ** 2
    for name, v in var.items():
        assert r["critical_speed_std"][name] == pytest.approx(math.sqrt(v), rel=1e-5)


def test_monte_carlo_agrees_with_first_order_where_the_speeds_are_far_apart(pista):
    _, r = pista
    mc = r["monte_carlo"]
    assert mc["n"] == 400 and mc["valid"] == 400
    for name, sigma in r["critical_speed_std"].items():
        # A sample std of 400 draws is within ~3.5 % (1/sqrt(2N)) of the true one per standard
        # error; 15 % allows 4 standard errors plus the curvature of U_c over +-3 sigma.
        assert mc["std"][name] == pytest.approx(sigma, rel=0.15)
        assert mc["missing"][name] == 0
        assert mc["mean"][name] == pytest.approx(r["critical_speeds"][name], abs=0.2 * sigma)


def test_mode_table_of_the_json(pista):
    _, r = pista
    rows = r["modes"]["5"]
    assert [row["name"] for row in rows] == ["capsize", "weave", "weave", "caster"]
    for row in rows:
        assert set(row["eigenvector"]) == {"phi", "delta", "phi_dot", "delta_dot"}
        assert max(m for m, _ in row["eigenvector"].values()) == pytest.approx(1.0)
        re_, im = row["eigenvalue"]
        assert row["frequency_hz"] == pytest.approx(abs(im) / (2 * math.pi))
        assert (row["time_to_double"] is None) == (re_ <= 0)


def test_cli_json_for_two_designs(capsys):
    assert main(["analyze", str(PISTA), "meijaard_2007", "--at", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    names = [d["name"] for d in out["designs"]]
    assert names == ["Pista", "meijaard_2007"]
    bench = out["designs"][1]
    assert set(bench) >= {"name", "source", "model", "valid", "critical_speeds", "critical_speed_std",
                          "stable_intervals", "modes"}  # fmt: skip
    # Meijaard et al. (2007), section 5: weave 4.29238253634111, capsize 6.02426201538837 m/s.
    assert bench["critical_speeds"]["weave"] == pytest.approx(4.29238253634111, abs=1e-10)
    assert bench["critical_speeds"]["capsize"] == pytest.approx(6.02426201538837, abs=1e-10)
    assert bench["critical_speed_std"] == {"weave": 0.0, "capsize": 0.0}  # a built-in set is exact


def test_cli_text_and_figures(tmp_path, capsys):
    assert main(["analyze", str(PISTA), "--at", "2,5", "--speeds", "0.5:10:60", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "weave    3.6743 ± 0.0642 m/s" in text and "modes at 5 m/s, free control" in text
    folder = tmp_path / "Pista"
    assert json.loads((folder / "analysis.json").read_text())["name"] == "Pista"
    pngs = sorted(p.name for p in folder.glob("*.png"))
    assert pngs == ["bode_free_T_delta.png", "bode_free_T_phi.png", "eigenvalues_free.png", "pulse_free.png",
                    "root_locus_free.png"]  # fmt: skip


def test_toml_design_and_survey_base(tmp_path):
    design = tmp_path / "bike.toml"
    design.write_text('model = "whipple_meijaard_2007"\n[overrides]\nc = 0.09\n[std]\nc = 0.005\nw = 0\n')
    d = load_design(str(design))
    assert d.name == "bike" and d.std == {"c": 0.005} and float(d.p.c) == 0.09
    survey = tmp_path / "survey.toml"
    survey.write_text('name = "s"\nmodel = "whipple_meijaard_2007"\n[overrides]\nw = 1.1\n[std]\nw = 0.01\n'
                      "[speeds]\nstart = 1.0\nstop = 9.0\ncount = 5\n[parameters]\nc = { min = 0.05, max = 0.1, "
                      "count = 3 }\n")  # fmt: skip
    s = load_design(str(survey))
    assert s.name == "s" and float(s.p.w) == 1.1 and s.std == {"w": 0.01}
    bad = tmp_path / "bad.toml"
    bad.write_text('model = "whipple_meijaard_2007"\nspeed = 3\n')
    with pytest.raises(ValueError, match="unknown key"):
        load_design(str(bad))
    bad.write_text('model = "whipple_meijaard_2007"\n[std]\nq = 1.0\n')
    with pytest.raises(ValueError, match=r"std\.q"):
        load_design(str(bad))
    assert load_design("weir_125cc").model is jaxmoto.yeh_chen.model.YEH_CHEN
    bad.write_text('model = "whipple_meijaard_2007"\n[overrides]\nmB = -85.0\n')
    r = analyze_design(load_design(str(bad)), at=[5.0])
    assert not r["valid"] and "mB = -85.0" in r["validity"] and r["critical_speeds"] == {}


def test_cli_errors(capsys):
    assert main(["analyze", "no_such_bike"]) == 2
    assert "no such file or built-in parameter set: no_such_bike" in capsys.readouterr().err
    assert main(["analyze", "meijaard_2007", "--speeds", "5:1:10"]) == 2
    assert "--speeds" in capsys.readouterr().err
