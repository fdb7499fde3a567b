"""Parameter determination: Table 3 reproduction, RSM pipeline, direct fit."""

import numpy as np
import pytest

from brake_squeal import cea, fitting, model
from brake_squeal.errors import ConvergenceError, ParameterError


@pytest.mark.parametrize("row", fitting.PAPER_TABLE3)
def test_table3_reproduced_at_printed_theta(paper, row):
    """NOTES.md: c = 0 reproduces Table 3 row 5 to ~0.3 % (real part), 0.03 % (frequency).

    Rows with a small printed theta (row 7: 0.00064, two digits) are within 1 %."""
    lk1, lk2, theta, re, freq = row
    p = paper.replace(k1=2.37e9 + lk1 * 0.03e9, k2=2.1e9 + lk2 * 0.03e9, theta=theta)
    assert model.max_real_part(p, 0.9) == pytest.approx(re, rel=1e-2 if theta < 0.001 else 5e-3)
    assert cea.hopf_point(p, 0, 5).freq_hz == pytest.approx(freq, rel=3.5e-4)


def test_rsm_pipeline_reproduces_paper_solution(paper):
    r = fitting.fit_rsm(paper)
    # NOTES.md: k1 = 2.3658e9, k2 = 2.0862e9, theta = 0.001764; mu0 ~ 0.4004, 7168.6 Hz, Re ~ 712.8
    assert r.params.k1 == pytest.approx(2.3658e9, rel=1e-4)
    assert r.params.k2 == pytest.approx(2.0862e9, rel=1e-4)
    assert r.params.theta == pytest.approx(0.001764, rel=2e-3)
    assert r.achieved["hopf_mu"] == pytest.approx(0.4004, abs=2e-4)
    assert r.achieved["coalescence_hz"] == pytest.approx(7168.6, abs=0.1)
    assert r.achieved["re_at_mu_0_9"] == pytest.approx(712.8, abs=0.5)
    assert len(r.tables["table3"]) == 9 and len(r.tables["table2"]) == 5
    for row in r.tables["table3"]:      # theta really tuned to mu0 = 0.4
        p = paper.replace(k1=row["k1"], k2=row["k2"], theta=row["theta"])
        assert cea.hopf_point(p, 0, 5).mu == pytest.approx(0.4, abs=1e-9)


def test_response_surface_is_exact_for_quadratic_data():
    k1 = 2.37e9 + 0.03e9 * np.array([-1, -1, -1, 0, 0, 0, 1, 1, 1])
    k2 = 2.10e9 + 0.03e9 * np.array([-1, 0, 1, -1, 0, 1, -1, 0, 1])
    raw = np.array([3.0, 2e-9, -1e-9, 4e-19, 1e-19, -2e-19])
    r = raw[0] + raw[1] * k1 + raw[2] * k2 + raw[3] * k1**2 + raw[4] * k2**2 + raw[5] * k1 * k2
    s = fitting.fit_response_surface(k1, k2, r, 2.37e9, 2.1e9, 0.03e9)
    assert s.rms_residual < 1e-9
    assert s(2.36e9, 2.09e9) == pytest.approx(raw @ [1, 2.36e9, 2.09e9, 2.36e9**2, 2.09e9**2,
                                                      2.36e9 * 2.09e9], rel=1e-12)
    assert s.raw_coefficients() == pytest.approx(raw, rel=1e-6)
    with pytest.raises(ParameterError, match=">= 6 points"):
        fitting.fit_response_surface(k1[:5], k2[:5], r[:5], 2.37e9, 2.1e9, 0.03e9)


def test_direct_fit_meets_targets_to_1e6(paper):
    t = fitting.FitTargets()
    r = fitting.fit_direct(paper, t)
    a = fitting.achieved_values(r.params, t)
    assert abs(a["coalescence_hz"] / 7168.6 - 1) < 1e-6
    assert abs(a["hopf_mu"] / 0.4 - 1) < 1e-6
    assert abs(a["re_at_mu_0_9"] / 713.41 - 1) < 1e-6


def test_direct_fit_with_damping(paper):
    base = paper.replace(c1=2.0, c2=2.0)
    r = fitting.fit_direct(base, fitting.FitTargets(freq_hz=7170.0, mu0=0.41, re=700.0))
    h = cea.hopf_point(r.params, 0, 5)
    assert h.method is cea.HopfMethod.NUMERICAL
    assert h.mu == pytest.approx(0.41, rel=1e-6)
    assert h.freq_hz == pytest.approx(7170.0, rel=1e-6)
    assert model.max_real_part(r.params, 0.9) == pytest.approx(700.0, rel=1e-6)


def test_tune_theta_and_bad_targets(paper):
    th = fitting.tune_theta(paper.replace(k1=2.27e9, k2=2.1e9), 0.4)
    assert th == pytest.approx(0.0065, rel=0.03)      # paper Fig. 7: 0.0065 rad
    with pytest.raises(ConvergenceError, match="no theta"):
        fitting.tune_theta(paper, 0.4, theta_min=0.2, theta_max=0.3)
    with pytest.raises(ParameterError, match="target_freq must be > 0"):
        fitting.FitTargets(freq_hz=-1)
    with pytest.raises(ParameterError, match="target_mu0 must be finite"):
        fitting.FitTargets(mu0=float("nan"))
    with pytest.raises(ParameterError, match="method must be 'rsm' or 'direct'"):
        fitting.fit("newton")


def test_rsm_solution_is_the_same_on_other_blas_kernels():
    """The RSM pipeline's (k1, k2, theta) on three of OpenBLAS's kernels (AVX2+FMA Haswell,
    AVX Sandybridge, SSE3 Prescott; each in its own process, this run) agree within 1e-9
    relative: Eq. 22 is accepted by its residual (<= 1000 EPS), which pins (k1, k2) to
    ~1e-11 relative; theta comes from its response surface at that point. Seen: 2.5e-15 in
    k1, 1.3e-13 in theta."""
    import json
    import os
    import subprocess
    import sys
    code = ("import json; from brake_squeal import fitting; p = fitting.fit_rsm().params; "
            "print(json.dumps([p.k1, p.k2, p.theta]))")
    got = {}
    for core in ("Haswell", "Sandybridge", "Prescott"):
        env = dict(os.environ, OPENBLAS_CORETYPE=core)
        r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                           timeout=300)
        assert r.returncode == 0, (core, r.stderr[-2000:])
        got[core] = json.loads(r.stdout.strip().splitlines()[-1])
    ref = got["Haswell"]
    for core, vals in got.items():
        assert vals == pytest.approx(ref, rel=1e-9), (core, vals, ref)
    assert ref[0] == pytest.approx(2.3658e9, rel=1e-3) and ref[1] == pytest.approx(2.0862e9, rel=1e-3)
