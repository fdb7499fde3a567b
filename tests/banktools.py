"""Test helpers: small banks of minimal models with known, distinct squeal ranges."""

from brake_squeal import fitting
from brake_squeal.bank import Bank, save_bank
from brake_squeal.params import ModelParams

#: (name, stiffness scale, Hopf point mu0): frequency ~ 7168 Hz * sqrt(scale); with
#: mu(v) = 0.4625 - 0.025 v the coupling sets in below v_c ~ (0.4625 - mu0) / 0.025.
THREE_MODES = (("low", 0.5, 0.35), ("mid", 1.0, 0.40), ("high", 1.5, 0.43))


def make_bank(modes=THREE_MODES, base=None):
    """Bank of paper-like modes: k1, k2 scaled, theta tuned so the Hopf point is mu0."""
    base = ModelParams() if base is None else base
    out = []
    for _name, scale, mu0 in modes:
        p = base.replace(k1=base.k1 * scale, k2=base.k2 * scale)
        out.append(p.replace(theta=fitting.tune_theta(p, mu0)))
    return Bank(tuple(m[0] for m in modes), tuple(out))


def bank_file(path, modes=THREE_MODES, extra=None):
    """Write :func:`make_bank` as a bank file; returns (path, bank)."""
    bank = make_bank(modes)
    save_bank(path, bank, header="test bank", extra=extra)
    return path, bank
