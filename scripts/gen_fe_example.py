#!/usr/bin/env python3
"""Write ros_pkg/params/fe_cea_example.csv: an FE CEA friction sweep, mostly SYNTHETIC.

Owns: the example data of ``brake-squeal fit --fe-csv`` (README "Fitting a bank
from your FE CEA export"). May import: numpy and the core (``fe_cea``,
``fitting``, ``params``).

The paper (Sec. 2.1) lists eight unstable modes of its FE brake model at mu = 0.9
(4060.2, 5525.5, 7213.0, 8429.0, 9042.1, 11056, 11198, 11496 Hz) but publishes
curves only for the 7-ND mode, and of those only three numbers: coalescence
7168.6 Hz at mu0 = 0.4 and a real part of 713.41 1/s at mu = 0.9. So:

* ``m7nd`` is given in the three-target form (three rows), from the paper;
* the seven other modes are INVENTED: their curves are CEA loci of 2-DoF
  mode-coupling models with their own masses (not the fit's 1.2 / 1.0 kg, so the
  fit cannot be exact), a uniform shift -alpha/2 of the real parts (mass-
  proportional damping C = alpha M: stable rows slightly negative, as a damped FE
  model exports them), a frequency drift after coalescence (as the 7-ND mode's
  7168.6 -> 7213.0 Hz, which a 2-DoF model cannot follow) and seeded noise. The
  unstable branch's frequency at mu = 0.9 is the paper's listed value; Hopf points
  mu0 and real parts are chosen to differ (critical speeds (mu_s - mu0) / mu_k
  from ~0.9 to ~6.5 m/s with the paper's mu_s = 0.4625, mu_k = 0.025 s/m).
  Some modes give both branches, some only the unstable one.

Every row says where it came from in the ``source`` column. Deterministic (seed
20240607): ``python scripts/gen_fe_example.py [--out FILE]``; then
``brake-squeal fit --fe-csv ros_pkg/params/fe_cea_example.csv --out
ros_pkg/params/bank_example.yaml --force`` writes the example bank.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "ros_pkg"))

from brake_squeal import fe_cea, fitting  # noqa: E402
from brake_squeal.params import ModelParams  # noqa: E402

SEED = 20240607
OUT = ROOT / "ros_pkg" / "params" / "fe_cea_example.csv"

#: The paper's 7-ND mode in the three-target form: (mu, freq_hz, real_part, source).
M7ND = (
    (0.2, 7168.6, 0.0, "paper Sec. 2.1 (three-target form): stable side marker, frequency not used"),
    (0.4, 7168.6, 0.0, "paper Sec. 2.1: Hopf point mu0 = 0.4, coalescence frequency 7168.6 Hz"),
    (0.9, 7213.0, 713.41, "paper Sec. 2.1: real part 713.41 1/s at mu = 0.9 (frequency 7213.0 Hz "
                          "from its list, not used)"),
)

#: Invented modes: FE mode number, unstable frequency at mu = 0.9 [Hz] (the paper's
#: list), mu0 [-], max real part at 0.9 [1/s], generating masses m1, m2 [kg],
#: alpha / 2 [1/s], frequency drift after coalescence [1 per unit mu], branches,
#: the branch standing for the unstable one below coalescence, mu grid.
INVENTED = (
    (9, 4060.2, 0.44, 160.0, 1.0, 1.1, 0.4, 0.004, "both", "lower", (0.0, 1.0, 51)),
    (14, 5525.5, 0.33, 880.0, 0.9, 1.1, 0.0, 0.002, "unstable", "lower", (0.0, 1.0, 101)),
    (31, 8429.0, 0.38, 520.0, 1.5, 0.9, 1.0, 0.005, "both", "lower", (0.0, 1.0, 101)),
    (35, 9042.1, 0.30, 1450.0, 1.0, 1.0, 0.6, 0.001, "unstable", "upper", (0.1, 1.0, 46)),
    (44, 11056.0, 0.42, 330.0, 1.3, 1.2, 1.5, 0.003, "both", "upper", (0.0, 1.0, 81)),
    (46, 11198.0, 0.36, 1100.0, 0.8, 0.7, 0.0, 0.0, "unstable", "lower", (0.0, 1.0, 51)),
    (49, 11496.0, 0.41, 640.0, 1.1, 1.4, 0.8, 0.005, "both", "lower", (0.0, 1.0, 101)),
)
SYNTHETIC = ("synthetic: invented for the example (the paper publishes only this mode's "
             "frequency at mu = 0.9)")


def generating_model(f09, mu0, re09, m1, m2):
    """Undamped 2-DoF model at masses (m1, m2) with the unstable frequency ``f09`` at
    mu = 0.9, Hopf point ``mu0`` and real part ``re09`` at 0.9 (direct fit, iterated
    on the coalescence-frequency target)."""
    base = ModelParams(m1=m1, m2=m2)
    fc = f09
    for _ in range(6):
        t = fitting.FitTargets(freq_hz=fc, mu0=mu0, re=re09)
        p = fitting.fit_direct(base, t, x0=fitting.direct_start(t, base)).params
        lam = fitting.upper_eigenvalues(p, [0.9])[0]
        fc *= f09 / (lam[np.argmax(lam.real)].imag / (2.0 * np.pi))
    return p


def invented_rows(rng, number, f09, mu0, re09, m1, m2, half_alpha, drift, branches, below, grid):
    """CSV rows of one invented mode (clean loci, damping shift, drift, noise)."""
    p = generating_model(f09 / (1.0 + drift * (0.9 - mu0)), mu0, re09, m1, m2)
    mu, f, re = fe_cea.model_rows(p, np.round(np.linspace(*grid), 6), branches, below)
    coupled = np.abs(re) > 0.0
    mu_c = fitting.achieved_values(p)["hopf_mu"]
    f = f * (1.0 + drift * np.clip(mu - mu_c, 0.0, None) * coupled)
    re = re - half_alpha
    f = f + rng.normal(0.0, 2e-4 * f)                                  # 0.02 % (~1-2 Hz)
    noisy = re + rng.normal(0.0, 0.01 * np.abs(re) + 0.02)
    stable = np.minimum(noisy, -0.25 * half_alpha) if half_alpha > 0 else np.zeros_like(re)
    re = np.where(coupled, noisy, stable)                  # stable rows stay <= 0 (0 undamped)
    order = np.lexsort((f, mu))
    return [(number, float(mu[i]), float(f[i]), float(re[i]), SYNTHETIC) for i in order]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(SEED)
    rows = []
    for spec in INVENTED:
        rows += invented_rows(rng, *spec)
        if spec[0] == 14:                                               # keep frequency order
            rows += [("m7nd", *r) for r in M7ND]
    fe_cea.write_fe_csv(args.out, rows, extra=("source",))
    print(f"wrote {args.out}: {len(rows)} rows, {len(INVENTED) + 1} modes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
