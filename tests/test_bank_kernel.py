"""Bank kernel: one compiled call integrates every mode of a bank, each at its own step.

A bank of one is bit-for-bit :class:`Integrator`; each mode of a larger bank is the
single-mode simulation of that mode at its step ``h_i``; divergence names the mode.
(Speed is measured by ``scripts/bench --only kernel``, not asserted here.)
"""

import math

import numpy as np
import pytest

from brake_squeal import transient as T
from brake_squeal.bank import Bank
from brake_squeal.errors import DivergenceError, ParameterError


def _scaled(p, f_hz):
    """The paper's mode moved to coalescence frequency ~f_hz (frequency ~ sqrt(k))."""
    s = (f_hz / 7168.0) ** 2
    return p.replace(k1=p.k1 * s, k2=p.k2 * s)


def _bank(p, freqs, **mode_changes):
    modes = [_scaled(p, f).replace(**mode_changes) for f in freqs]
    return Bank(tuple(f"m{i}_{int(f)}" for i, f in enumerate(freqs)), tuple(modes))


def _bits(a):
    return np.ascontiguousarray(a).view(np.uint64)


def test_bank_of_one_is_bit_for_bit_the_integrator(paper):
    """Several calls, decimation 5 with block lengths that leave a decimation phase."""
    ref = T.Integrator(paper)
    bank = T.BankIntegrator(Bank.of(paper))
    assert bank.dt == ref.dt and bank.n_modes == 1 and bank.reference == 0
    out1, mu1 = np.empty((400, 4)), np.empty(400)
    out, mu = np.empty((400, 1, 4)), np.empty((400, 1))
    for n_steps, v in [(7, 2.5), (1003, 2.5), (998, 0.5), (1, 0.5), (1500, 3.5), (0, 3.5), (501, 2.5)]:
        a, am = ref.advance(n_steps, v, 100.0, 5, out1, mu1)
        b, bm = bank.advance(n_steps, v, 100.0, 5, out, mu)
        assert b.shape == (a.shape[0], 1, 4) and bm.shape == (a.shape[0], 1)
        assert np.array_equal(_bits(a), _bits(b[:, 0])) and np.array_equal(_bits(am), _bits(bm[:, 0]))
        assert np.array_equal(_bits(ref.state), _bits(bank.state[0]))
        assert bank.steps == ref.steps and bank.time_s == ref.time_s
    # default output buffers, and a ModelParams is a bank of one
    it = T.BankIntegrator(paper)
    b, bm = it.advance(12, 2.5, 100.0, 5)
    assert b.shape == (2, 1, 4) and bm.shape == (2, 1)


def test_bank_of_one_simulation_equals_simulate(paper):
    r = T.simulate_bank(Bank.of(paper), 2.5, duration=0.02, decimation=5)
    s = T.simulate(paper, 2.5, duration=0.02, decimation=5)
    assert np.array_equal(r.states[:, 0], s.states) and np.array_equal(r.mu[:, 0], s.mu)
    assert np.array_equal(r.t, s.t) and np.array_equal(r.final_state[0], s.final_state)
    assert r.steps == s.steps and r.dt == s.dt and r.names == ("mode",)
    assert np.array_equal(r.y_dot, s.states[:, 3])


@pytest.mark.parametrize("law,freqs,decimation", [
    ("paper", (5525.0, 11496.0, 7168.0), 5),
    ("signed", (4060.0, 11496.0, 8429.0), 4),
    ("paper", (4060, 5525, 7213, 8429, 9042, 11056, 11198, 11496, 6000), 3),   # 16 lanes
])
def test_each_mode_is_its_single_mode_simulation(paper, law, freqs, decimation):
    """Mode i at h_i = decimation dt / n_i equals simulate(mode_i, dt=h_i, decimation=n_i)."""
    bank = _bank(paper.replace(friction_law=law), freqs)
    r = T.simulate_bank(bank, 2.5, duration=0.01, decimation=decimation)
    it = T.BankIntegrator(bank)
    ref = int(np.argmax(freqs))
    assert r.reference == ref and it.reference == ref
    assert r.dt == T.default_dt(bank.modes[ref]) == it.dt == T.bank_default_dt(bank)
    n_i, h_i = r.steps_per_sample, r.dts
    assert n_i[ref] == decimation and h_i[ref] == r.dt
    assert np.array_equal(n_i, it.steps_per_sample(decimation))
    sample_dt = decimation * r.dt
    for i, p in enumerate(bank.modes):
        nominal = T.default_dt(p)
        assert it.dts[i] == nominal
        assert n_i[i] == math.ceil(sample_dt / nominal - 1e-9) and h_i[i] <= nominal * (1 + 1e-9)
        assert h_i[i] * n_i[i] == pytest.approx(sample_dt, rel=1e-14)
        s = T.simulate(p, 2.5, duration=r.t.size * n_i[i] * h_i[i], dt=h_i[i], decimation=int(n_i[i]))
        assert s.t.size == r.t.size
        scale = np.abs(s.states).max(axis=0)
        assert np.all(np.abs(r.states[:, i] - s.states) <= 1e-12 * scale), i
        assert np.all(np.abs(r.mu[:, i] - s.mu) <= 1e-12), i
        assert np.all(np.abs(r.final_state[i] - s.final_state) <= 1e-12 * scale), i
        m = r.mode_result(bank.names[i])
        assert m.dt == h_i[i] and m.steps == r.t.size * n_i[i] and m.states is not None
    assert np.array_equal(r.y_dot, r.states[:, :, 3].sum(axis=1))
    assert r.states.shape == (r.t.size, len(freqs), 4) and r.mu.shape == (r.t.size, len(freqs))
    assert r.steps == r.t.size * decimation and r.sample_dt == sample_dt


def test_blocks_equal_one_call(paper):
    bank = _bank(paper, (5525.0, 11496.0, 7168.0))
    a, b = T.BankIntegrator(bank), T.BankIntegrator(bank)
    out, mu = np.empty((500, 3, 4)), np.empty((500, 3))
    whole, whole_mu = (x.copy() for x in a.advance(1500, 2.5, 100.0, 5, out, mu))
    parts = [tuple(x.copy() for x in b.advance(n, 2.5, 100.0, 5, out, mu)) for n in (5, 500, 0, 995)]
    assert np.array_equal(np.concatenate([p[0] for p in parts]), whole)
    assert np.array_equal(np.concatenate([p[1] for p in parts]), whole_mu)
    assert np.array_equal(a.state, b.state) and a.steps == b.steps == 1500
    assert a.time_s == pytest.approx(1500 * a.dt, rel=1e-12)


def test_divergence_names_the_first_mode_and_keeps_the_partial_result(paper):
    """mu = 0.9 without slope: flutter in the two modes with mu0 < 0.9 (the faster first);
    the mode with theta = 0.0005 (mu0 = 1.4) stays bounded."""
    p = paper.replace(mu_s=0.9, mu_k=0.0)
    modes = (p.replace(theta=0.0005), _scaled(p, 5000.0), _scaled(p, 10750.0))
    bank = Bank(("stable", "slow", "fast"), modes)
    dec = 5
    it = T.BankIntegrator(bank)
    n_i, h_i = it.steps_per_sample(dec), it.mode_dts(dec)
    diverged_at = []
    for i, q in enumerate(modes):
        try:
            T.simulate(q, 1.0, duration=0.05, dt=h_i[i], decimation=int(n_i[i]))
            diverged_at.append(math.inf)
        except DivergenceError as exc:
            diverged_at.append(exc.result.steps * h_i[i])
            if i == 2:
                single = exc.result
    assert diverged_at[0] == math.inf and diverged_at[2] < diverged_at[1] < math.inf
    n_steps = int(round(0.05 / it.dt)) // dec * dec
    out, mu = np.empty((n_steps // dec, 3, 4)), np.empty((n_steps // dec, 3))
    with pytest.raises(DivergenceError, match="mode fast") as exc:
        it.advance(n_steps, 1.0, 100.0, dec, out, mu)
    e = exc.value
    assert e.mode == 2 and e.mode_name == "fast"
    states, mus = e.result
    k = states.shape[0]
    assert k == single.t.size and 0 < k < n_steps // dec
    assert np.all(np.isfinite(states)) and np.all(np.isfinite(mus))
    # the diverged mode at its last good step, the others at the last complete sample
    assert np.allclose(it.state[2], single.final_state, rtol=1e-6, atol=0)
    assert np.all(np.abs(it.state[2]) < 1e6)
    assert np.array_equal(it.state[:2], states[-1, :2])
    assert it.steps == k * dec and it.time_s == pytest.approx(k * dec * it.dt, rel=1e-12)
    # simulate_bank: the partial BankResult
    with pytest.raises(DivergenceError, match="diverged") as exc:
        T.simulate_bank(bank, 1.0, duration=0.05, decimation=dec)
    res = exc.value.result
    assert exc.value.mode == 2 and res.diverged and res.diverged_mode == 2 and res.t.size == k
    assert np.array_equal(res.states, states)


def test_whole_samples_and_shapes_are_checked(paper):
    bank = _bank(paper, (5525.0, 11496.0))
    it = T.BankIntegrator(bank)
    with pytest.raises(ValueError, match="multiple of decimation"):
        it.advance(7, 2.5, 100.0, 5)
    with pytest.raises(ValueError, match="multiple of decimation"):
        it.advance(-5, 2.5, 100.0, 5)
    with pytest.raises(ValueError, match="out must be"):
        it.advance(10, 2.5, 100.0, 5, np.empty((2, 3, 4)), np.empty((2, 3)))
    assert it.steps == 0 and np.all(it.state == 0.0)
    T.BankIntegrator(Bank.of(paper)).advance(7, 2.5, 100.0, 5)      # one mode: any n_steps
    # too small an output buffer: integrated, not stored
    states, _ = it.advance(20, 2.5, 100.0, 5, np.empty((2, 2, 4)), np.empty((2, 2)))
    assert states.shape[0] == 2 and it.steps == 20


def test_state_set_params_and_dt(paper):
    bank = _bank(paper, (5525.0, 11496.0))
    x0 = np.array([[0.0, 0.0, 0.01, 0.0], [0.0, 0.0, 0.0, 0.02]])
    it = T.BankIntegrator(bank, state=x0)
    assert np.array_equal(it.state, x0) and it.names == bank.names
    it.advance(10, 2.5, 100.0, 5)
    moved = it.state.copy()
    dt, steps = it.dt, it.steps
    it.set_params(bank.replace_shared(mu_k=0.03))
    assert np.array_equal(it.state, moved) and it.dt == dt and it.steps == steps
    it.set_params(bank, steps_per_period=80)
    assert it.dt == T.default_dt(bank.modes[1], 80) and it.dts[0] == T.default_dt(bank.modes[0], 80)
    assert np.array_equal(it.state, moved)
    faster = Bank(bank.names, (_scaled(paper, 12000.0), bank.modes[1]))
    it.set_params(faster, steps_per_period=40)
    assert it.reference == 0 and it.dt == T.default_dt(faster.modes[0])
    with pytest.raises(ParameterError, match="modes"):
        it.set_params(Bank.of(paper))
    it.set_params(bank)
    it.state[:] = 0.0                      # in place, as the engine resets after a divergence
    assert np.all(it.state == 0.0)
    it.dt = dt / 2
    assert it.mode_dts(5)[1] == dt / 2 and it.steps_per_sample(5)[1] == 5
    assert it.steps_per_sample(5)[0] == math.ceil(2.5 * dt / it.dts[0] - 1e-9)
    with pytest.raises(ParameterError):
        T.BankIntegrator(bank, steps_per_period=2)


def test_simulate_command_with_a_bank_file(cli, tmp_path, paper):
    """A single-mode file keeps today's output; a 3-mode bank adds "modes" and per-mode columns."""
    import json

    from brake_squeal.bank import save_bank
    one, three = tmp_path / "one.yaml", tmp_path / "three.yaml"
    bank = _bank(paper, (5525.0, 11496.0, 7168.0))
    save_bank(one, Bank.of(paper))
    save_bank(three, bank)
    code, out, err = cli("simulate", "--params", str(one), "--speed", "2.5", "--duration", "0.02", "--json")
    assert code == 0, err
    d1 = json.loads(out)
    code, out, err = cli("simulate", "--speed", "2.5", "--duration", "0.02", "--json")
    d0 = json.loads(out)
    assert set(d1) == set(d0) and "modes" not in d1
    assert {k: v for k, v in d1.items() if k not in ("wall_s", "realtime_factor")} == \
        {k: v for k, v in d0.items() if k not in ("wall_s", "realtime_factor")}
    npz, csv, png = tmp_path / "b.npz", tmp_path / "b.csv", tmp_path / "b.png"
    code, out, err = cli("simulate", "--params", str(three), "--speed", "2.5", "--duration", "0.02",
                         "--out", str(npz), "--plot", str(png), "--json")
    assert code == 0, err
    d = json.loads(out)
    assert set(d0) <= set(d) and d["n_modes"] == 3 and d["reference_mode"] == bank.names[1]
    assert [m["name"] for m in d["modes"]] == list(bank.names)
    for m, f in zip(d["modes"], (5525.0, 11496.0, 7168.0)):
        assert m["max_abs_Ydot_last_0_1s"] > 0 and m["dominant_freq_hz"] == pytest.approx(f, rel=0.02)
    data = np.load(npz)
    assert data["states"].shape == (d["samples"], 3, 4)
    assert np.array_equal(data["Ydot"], data["states"][:, :, 3].sum(axis=1))
    assert np.array_equal(data[f"Ydot_{bank.names[0]}"], data["states"][:, 0, 3])
    assert d["max_abs_Ydot_last_0_1s"] == pytest.approx(np.abs(data["Ydot"]).max())
    assert png.stat().st_size > 10_000
    code, out, err = cli("simulate", "--params", str(three), "--speed", "2.5", "--duration", "0.01",
                         "--out", str(csv))
    assert code == 0, err
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:5] == ["t_s", "X_m", "Y_m", "Xdot_m_per_s", "Ydot_m_per_s"]
    assert f"{bank.names[2]}_Ydot_m_per_s" in header and f"{bank.names[2]}_mu" in header
    assert "m1_11496" in out and "sum" in out


@pytest.mark.parametrize("law", ["paper", "signed"])
def test_undamped_bank_kernel_is_the_damped_one_without_its_zero_terms(paper, law):
    """Every mode with c1 = c2 = 0 selects the kernel without the damping terms (exactly zero
    there); its samples equal the damped kernel's on the same bank to 1e-12 of each
    component's scale over 8000 steps both ways (measured 1.2e-14: the fast-math sums group
    the remaining terms otherwise, not bit for bit). A damped mode selects the damped kernel,
    each mode still its single-mode simulation."""
    from brake_squeal import transient_kernels as K
    bank = _bank(paper.replace(friction_law=law), (5525.0, 11496.0, 7168.0))
    runs = []
    for damped in (True, False):
        it = T.BankIntegrator(bank)
        assert it._segments_kernel is K.bank_segments_kernel(law, False)
        it._segments_kernel = K.bank_segments_kernel(law, damped)
        a, _ = it.advance(5 * 800, 2.5, 100.0, 5)
        b, _ = it.advance(5 * 800, -1.5, 60.0, 5)
        runs.append(np.concatenate([a, b]))
    scale = np.abs(runs[0]).max(axis=0)
    assert np.all(np.abs(runs[0] - runs[1]) <= 1e-12 * scale)
    damped_bank = _bank(paper.replace(friction_law=law), (5525.0, 11496.0), c1=5.0, c2=5.0)
    assert T.BankIntegrator(damped_bank)._segments_kernel is K.bank_segments_kernel(law, True)
    r = T.simulate_bank(damped_bank, 2.5, duration=0.01, decimation=5)
    for i, p in enumerate(damped_bank.modes):
        s = T.simulate(p, 2.5, duration=r.t.size * r.steps_per_sample[i] * r.dts[i], dt=r.dts[i],
                       decimation=int(r.steps_per_sample[i]))
        assert np.all(np.abs(r.states[:, i] - s.states) <= 1e-12 * np.abs(s.states).max(axis=0))
