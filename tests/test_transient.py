"""Compiled RK4 kernel: accuracy against DOP853, reference amplitudes, v = 0, steps, ensemble."""

import functools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from brake_squeal import cea, model, transient as T
from brake_squeal.errors import DivergenceError, ParameterError


def _reference(p, v, t_eval):
    sol = solve_ivp(lambda t, s: T.rhs(p, s, v), (0.0, t_eval[-1]), np.zeros(4), method="DOP853",
                    rtol=1e-10, atol=1e-14, t_eval=t_eval)
    return sol.y.T


@pytest.mark.parametrize("spp,bound", [(40, 0.02), (80, 1.5e-3)])
def test_accuracy_against_dop853(paper, spp, bound):
    """Relative max error of Y' over 0.05 s (~360 periods); measured 1.0 % and 0.066 %."""
    r = T.simulate(paper, 2.5, duration=0.05, steps_per_period=spp)
    ref = _reference(paper, 2.5, r.t[::25])
    err = np.abs(r.states[::25, 3] - ref[:, 3]).max() / np.abs(ref[:, 3]).max()
    assert err < bound


def test_rhs_equals_linear_model_for_constant_friction(paper):
    p = paper.replace(mu_k=0.0, mu_s=0.3)
    s = np.array([1e-6, -3e-6, 0.2, -0.4])
    acc = np.linalg.solve(model.mass_matrix(p), model.force_vector(p)
                          - model.damping_matrix(p, 0.3) @ s[2:] - model.stiffness_matrix(p, 0.3) @ s[:2])
    assert T.rhs(p, s, 2.0)[2:] == pytest.approx(acc, rel=1e-12)


def test_default_step_is_40_per_coalescence_period(paper):
    f = cea.hopf_point(paper).freq_hz
    assert T.default_dt(paper) == pytest.approx(1.0 / (40 * f))
    assert T.Integrator(paper, steps_per_period=80).dt == pytest.approx(1.0 / (80 * f))


@pytest.mark.parametrize("c,v,expected,rel", [
    (0.0, 2.5, 0.488, 0.03), (0.0, 0.5, 0.652, 0.03), (0.0, 3.5, 0.028, 0.1),
    (5.0, 2.5, 0.371, 0.03), (5.0, 0.5, 0.584, 0.03), (5.0, 3.5, 0.0064, 0.15),
])
def test_limit_cycle_amplitudes_match_reference(paper, c, v, expected, rel):
    """NOTES.md: max |Ydot| over t in [0.4, 0.5] s, RK4 at 40 steps/period from rest."""
    r = T.simulate(paper.replace(c1=c, c2=c), v, duration=0.5)
    assert np.abs(r.states[r.t >= 0.4, 3]).max() == pytest.approx(expected, rel=rel)


def test_growth_at_3_5_is_slow(paper):
    """At 3.5 m/s steady sliding is only weakly unstable (~3.8 1/s): small, slowly growing."""
    r = T.simulate(paper, 3.5, duration=0.5)
    a1 = np.abs(r.states[(r.t > 0.1) & (r.t < 0.2), 3]).max()
    a2 = np.abs(r.states[r.t > 0.4, 3]).max()
    assert 1.0 < a2 / a1 < np.exp(3.85 * 0.3) * 1.5


@pytest.mark.parametrize("c", [0.0, 5.0])
def test_disc_stopped_holds_or_decays(paper, c):
    """v = 0: friction fades out (mu = 0), no NaN; undamped vibration is held, damped decays."""
    p = paper.replace(c1=c, c2=c)
    x0 = T.initial_state(p, "equilibrium", v=0.0)
    r = T.simulate(p, 0.0, duration=0.2, initial=x0 + np.array([0, 0, 0.01, 0.01]))
    assert np.all(np.isfinite(r.states)) and np.all(r.mu == 0.0)
    amp_start = np.abs(r.states[r.t < 0.01, 3]).max()
    amp_end = np.abs(r.states[r.t > 0.19, 3]).max()
    if c == 0.0:
        assert amp_end == pytest.approx(amp_start, rel=0.05)
    else:
        assert amp_end < 0.8 * amp_start      # modal decay ~ c/(2m) ~ 2 1/s: e^-0.4 = 0.67


def test_speed_step_and_block_chaining(paper):
    """ZOH series equals block-wise integration; the step to 0.5 m/s makes it squeal."""
    r = T.simulate_series(paper, [0.0, 0.05], [3.5, 0.5], [100.0, 100.0], 0.15)
    it = T.Integrator(paper)
    n1 = int(round(0.05 / it.dt))
    a, _ = it.advance(n1, 3.5, 100.0)
    b, _ = it.advance(int(round(0.15 / it.dt)) - n1, 0.5, 100.0)
    assert np.array_equal(np.vstack([a, b]), r.states)
    assert r.speed[0] == 3.5 and r.speed[-1] == 0.5
    assert np.abs(r.states[r.t > 0.14, 3]).max() > 10 * np.abs(r.states[r.t < 0.05, 3]).max()


def test_ensemble_equals_one_by_one(paper):
    speeds = [0.5, 2.5, 3.5]
    ens = T.simulate_ensemble(paper, speeds, duration=0.02, decimation=3)
    for v, e in zip(speeds, ens):
        single = T.simulate(paper, v, duration=0.02, decimation=3)
        assert np.array_equal(e.states, single.states)
        assert np.array_equal(e.final_state, single.final_state)
    p2 = [paper, paper.replace(c1=5.0, c2=5.0)]
    ens = T.simulate_ensemble(p2, 2.5, duration=0.02)
    assert np.array_equal(ens[1].states, T.simulate(p2[1], 2.5, duration=0.02).states)


def test_divergence_stops_with_partial_data(paper):
    """No friction slope and mu = 0.9: pure flutter at ~714 1/s grows without bound."""
    p = paper.replace(mu_s=0.9, mu_k=0.0)
    with pytest.raises(DivergenceError, match="diverged") as exc:
        T.simulate(p, 1.0, duration=0.2)
    res = exc.value.result
    assert res.diverged and 0 < res.t.size < 0.2 / res.dt
    assert np.all(np.isfinite(res.states))


@pytest.mark.parametrize("kwargs,match", [
    (dict(speed=float("nan")), "speed must be finite"),
    (dict(speed=1.0, force=-1.0), "force must be >= 0"),
    (dict(speed=1.0, force=float("inf")), "force must be finite"),
    (dict(speed=1.0, duration=-1.0), "duration must be >= 0"),
    (dict(speed=1.0, steps_per_period=1e9), "steps_per_period must be <= 100000"),
    (dict(speed=1.0, steps_per_period=2), "steps_per_period must be >= 4"),
    (dict(speed=1.0, duration=1e6), "more than"),
    (dict(speed=1.0, duration=100.0), "output samples exceed"),
])
def test_bad_inputs(paper, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        T.simulate(paper, **kwargs)


def test_bad_series_and_initial(paper):
    with pytest.raises(ParameterError, match="t_knots must start at 0"):
        T.simulate_series(paper, [0.1, 0.2], [1, 1], [1, 1], 0.01)
    with pytest.raises(ParameterError, match="initial must be"):
        T.simulate(paper, 1.0, duration=0.001, initial="moving")


# ------------------------------------------------------------------ the flattened step
@functools.cache
def _both_steps():
    """A compiled function: (classic RK4 step, flattened step, its carried forms, the carried
    forms of its new state) of one state (compiled once per session)."""
    import numba
    from brake_squeal import transient_kernels as K

    @numba.njit
    def both(pv, v, force, h, s, table, signed, scheme):
        k = K._coeffs(pv, v, force)
        K._step_table(table, 0, 1, pv, h, k, scheme)
        f1, f2, f3, f4 = K._carried(table, 0, 1, s[0], s[1], s[2], s[3])
        a = K._rk4_step(k, h, s[0], s[1], s[2], s[3])
        if signed:
            b = K._flat_step(table, 0, 1, s[0], s[1], s[2], s[3], f1, f2, f3, f4, True)
        else:
            b = K._flat_step(table, 0, 1, s[0], s[1], s[2], s[3], f1, f2, f3, f4, False)
        c = K._carried(table, 0, 1, b[0], b[1], b[2], b[3])
        return (np.array([a[0], a[1], a[2], a[3]]), np.array([b[0], b[1], b[2], b[3]]),
                np.array([b[4], b[5], b[6], b[7]]), np.array([c[0], c[1], c[2], c[3]]))
    return both


def _one_step_both(p, v, force, h, s, scheme=0):
    from brake_squeal import transient_kernels as K
    return _both_steps()(K.param_vector(p), float(v), float(force), float(h),
                         np.asarray(s, dtype=float), np.full(K.TABLE_ROWS, np.nan),
                         p.friction_law == "signed", scheme)


@pytest.mark.parametrize("law", ["paper", "signed"])
@pytest.mark.parametrize("v,force", [(2.5, 100.0), (-2.0, 100.0), (0.004, 100.0), (25.0, 100.0),
                                     (3.0, 0.3), (0.0, 100.0)])
def test_flattened_step_is_rk4_to_rounding(paper, law, v, force):
    """The single-mode kernel's step (affine in the state and the stages' friction terms,
    its table in double-double) is the classic RK4 step regrouped: equal to ~1e-15 of each
    component's scale, at the kinks' sides (mu clamped at 25 m/s, the fades below v_stop and
    f_contact, v = 0, backwards), for both laws; the carried forms are those of the new state."""
    p = paper.replace(friction_law=law)
    h = T.default_dt(p)
    rng = np.random.default_rng(7)
    scale = np.array([2e-5, 2e-5, 0.6, 0.6])
    for _ in range(20):
        s = rng.normal(size=4) * scale
        a, b, carried, fresh = _one_step_both(p, v, force, h, s)
        assert np.all(np.abs(a - b) <= 1e-14 * scale), (a, b)
        assert np.allclose(carried, fresh, rtol=1e-12, atol=1e-12 * np.abs(fresh).max())
    a, b, _, _ = _one_step_both(p, v, force, 0.0, scale)
    assert np.array_equal(b, scale)                       # h = 0: the identity, exactly


@pytest.mark.parametrize("scheme", [0, 1])
def test_kept_table_is_the_fresh_one_bit_for_bit(paper, scheme):
    """rk4_blocks with its table kept across calls (and across inputs, rebuilt when the
    parameters, the step, the scheme or, for ETD, the static mu (fade, direction) change)
    gives rk4_segments' results bit for bit."""
    from brake_squeal import transient_kernels as K
    pv, dt = K.param_vector(paper), T.default_dt(paper)
    table = np.full(K.TABLE_ROWS, np.nan)
    for pv_i, dt_i, v, force in [(pv, dt, 2.5, 100.0), (pv, dt, 1.0, 60.0), (pv, dt * 0.5, 1.0, 60.0),
                                 (pv, dt * 0.5, 0.004, 60.0), (pv, dt * 0.5, 1.0, 0.5),
                                 (K.param_vector(paper.replace(k1=2.2e9)), dt, -2.0, 100.0)]:
        runs = []
        for tab in (table, None):
            st, out, mu = np.zeros(4), np.empty((60, 4)), np.empty(60)
            args = (st, pv_i, dt_i, np.array([v]), np.array([force]), np.array([300]), 5, 0, out, mu)
            r = K.rk4_blocks(*args, tab, scheme) if tab is not None else K.rk4_segments(*args, scheme)
            runs.append((r, st.copy(), out[:r[0]].copy(), mu[:r[0]].copy()))
        (ra, sa, oa, ma), (rb, sb, ob, mb) = runs
        assert ra == rb and np.array_equal(sa, sb) and np.array_equal(oa, ob) and np.array_equal(ma, mb)


# ------------------------------------------------------------------ ETD-RK4 ('etd4')
def _phi(z, k):
    """phi_k(z) of a square matrix from one matrix exponential of the augmented block matrix
    (independent of the kernel's Taylor series)."""
    from scipy.linalg import expm
    n = z.shape[0]
    m = np.zeros(((k + 1) * n, (k + 1) * n))
    m[:n, :n] = z
    for j in range(k):
        m[j * n:(j + 1) * n, (j + 1) * n:(j + 2) * n] = np.eye(n)
    return expm(m)[:n, k * n:(k + 1) * n]


def _linear_part(p, v, force):
    """(L, b) with s' = L s + b the model at mu held at its static value (the paper law with
    mu_k = 0, the fade and the direction included): exact columns of an affine map."""
    lin = p.replace(mu_k=0.0, friction_law="paper")
    b = T.rhs(lin, np.zeros(4), v, force)
    return np.column_stack([T.rhs(lin, e, v, force) - b for e in np.eye(4)]), b


def _etd_step_reference(p, v, force, h, s):
    """One ETD-RK4 step (Cox & Matthews 2002, their eq. 26) in numpy: L from the model's
    right-hand side at constant friction, the remainder G = rhs - L s from T.rhs."""
    lm, _b = _linear_part(p, v, force)
    g = lambda x: T.rhs(p, x, v, force) - lm @ x          # noqa: E731
    e2, p1h = _phi(h * lm / 2, 0), _phi(h * lm / 2, 1)
    e, p1, p2, p3 = (_phi(h * lm, k) for k in range(4))
    a = e2 @ s + h / 2 * p1h @ g(s)
    b = e2 @ s + h / 2 * p1h @ g(a)
    c = e2 @ a + h / 2 * p1h @ (2 * g(b) - g(s))
    return e @ s + h * ((p1 - 3 * p2 + 4 * p3) @ g(s) + 2 * (p2 - 2 * p3) @ (g(a) + g(b))
                        + (4 * p3 - p2) @ g(c))


@pytest.mark.parametrize("law", ["paper", "signed"])
@pytest.mark.parametrize("v,force", [(2.5, 100.0), (-2.0, 100.0), (0.004, 100.0), (25.0, 100.0),
                                     (3.0, 0.3), (0.0, 100.0)])
def test_etd_step_is_etdrk4(paper, law, v, force):
    """The kernel's ETD step (its table from a Taylor series of phi_0..phi_3 and affine forms,
    run by the RK4 step's code) is an independent ETD-RK4 step (scipy's expm, T.rhs): equal
    to 1e-12 of each component's scale (measured 7e-16: the phi series to ~1 ulp, the forms
    rounded per entry), at the kinks' sides and both directions, for both laws; h = 0 is the
    identity, exactly."""
    p = paper.replace(friction_law=law)
    h = T.default_dt(p, 24)
    rng = np.random.default_rng(11)
    scale = np.array([2e-5, 2e-5, 0.6, 0.6])
    for _ in range(10):
        s = rng.normal(size=4) * scale
        _, b, carried, fresh = _one_step_both(p, v, force, h, s, scheme=1)
        ref = _etd_step_reference(p, v, force, h, s)
        assert np.all(np.abs(ref - b) <= 1e-12 * scale), (ref, b)
        assert np.allclose(carried, fresh, rtol=1e-12, atol=1e-12 * np.abs(fresh).max())
    _, b, _, _ = _one_step_both(p, v, force, 0.0, scale, scheme=1)
    assert np.array_equal(b, scale)


def test_etd_is_exact_for_the_linear_model(paper):
    """mu_k = 0: the model is linear and ETD-RK4 is its exact solution at any step: 2000 steps
    at 12 per period equal e^(Lt) s0 + t phi_1(Lt) b (one expm) to 1e-10 of the state's
    scale (measured 4e-13: rounding over 2000 steps of a growing oscillation; RK4 at this step
    is off by 20-40 %)."""
    p = paper.replace(mu_k=0.0, mu_s=0.3)
    v, force, n = 2.0, 100.0, 2000
    s0 = np.array([1e-6, -3e-6, 0.2, -0.4])
    dt = T.default_dt(p, 12)
    r = T.simulate(p, v, force, duration=n * dt, dt=dt, initial=s0, method="etd4")
    lm, b = _linear_part(p, v, force)
    t = n * dt
    exact = _phi(t * lm, 0) @ s0 + t * _phi(t * lm, 1) @ b
    scale = np.abs(r.states).max(axis=0)
    assert np.all(np.abs(r.final_state - exact) <= 1e-10 * scale), (r.final_state, exact)
    rk4 = T.simulate(p, v, force, duration=n * dt, dt=dt, initial=s0)
    assert np.abs(rk4.final_state - exact)[3] > 0.1 * scale[3]


def test_etd_accuracy_against_dop853(paper):
    """Max error of Y' over 0.05 s (into the limit cycle) against DOP853 at rtol 1e-10: ETD-RK4
    at 24 steps per period is more accurate than RK4 at 40 (measured 0.22 % against 1.0 %),
    at 40 steps per period 30x more (0.033 %)."""
    def err(**kw):
        r = T.simulate(paper, 2.5, duration=0.05, **kw)
        ref = _reference(paper, 2.5, r.t[::5])
        return np.abs(r.states[::5, 3] - ref[:, 3]).max() / np.abs(ref[:, 3]).max()
    e24, e40, rk40 = err(steps_per_period=24, method="etd4"), err(method="etd4"), err()
    assert e24 < 4e-3 and e40 < 7e-4
    assert e24 < 0.5 * rk40 and e40 < rk40 / 10


def test_etd_integrators_and_their_checks(paper):
    """A bank of one and Integrator run ETD bit for bit alike; an unknown method and fewer
    than 4 steps per period are refused; set_params keeps it."""
    from brake_squeal.bank import Bank
    it = T.Integrator(paper, steps_per_period=24, method="etd4")
    bk = T.BankIntegrator(paper, 24, method="etd4")
    a, _ = it.advance(3000, 2.5, 100.0, 3)
    b, _ = bk.advance(3000, 2.5, 100.0, 3)
    assert np.array_equal(a, b[:, 0, :])
    c = T.simulate(paper, 2.5, duration=3000 * it.dt, dt=it.dt, decimation=3, method="etd4")
    assert np.array_equal(a, c.states)
    assert not np.array_equal(a, T.simulate(paper, 2.5, duration=3000 * it.dt, dt=it.dt,
                                            decimation=3).states)
    bk.set_params(paper.replace(k1=2.3e9))
    assert bk.method is T.Method.ETD4
    with pytest.raises(ParameterError, match="integrator must be one of"):
        T.Integrator(paper, method="euler")
    with pytest.raises(ParameterError, match="at least 4 steps per period"):
        T.Integrator(paper, dt=1.0 / (3.5 * T.reference_frequency_hz(paper)),
                     method="etd4")


@pytest.mark.parametrize("law", ["paper", "signed"])
@pytest.mark.parametrize("v", [2.5, -2.0, 0.004])
def test_etd_bank_is_each_modes_etd(paper, law, v):
    """A bank of several modes under ETD-RK4 (its kernel: the scheme in matrix form, the lanes
    vectorised) gives each mode's single-mode ETD run at that mode's step (the table form of
    the same scheme) to 1e-11 of each component's scale over 600 samples (measured ~1e-13: the
    two forms group the same sums otherwise), and its mu; across a change of inputs, the
    direction and a set_params (the lanes' unit constants rebuilt when their key changes)."""
    from brake_squeal.bank import Bank
    p = paper.replace(friction_law=law)
    modes = (p, p.replace(k1=p.k1 * 0.6, k2=p.k2 * 0.6), p.replace(c1=30.0, c2=20.0),
             p.replace(k1=p.k1 * 1.8, k2=p.k2 * 1.8, theta=0.004))
    bank = Bank(tuple("abcd"), modes)
    bk = T.BankIntegrator(bank, 24, method="etd4")
    dec = 3
    hs, ns = bk.mode_dts(dec), bk.steps_per_sample(dec)
    singles = [T.Integrator(m, dt=hs[i], method="etd4") for i, m in enumerate(modes)]
    for vv, force in ((v, 100.0), (v, 40.0), (-v, 100.0)):
        out, mu = bk.advance(200 * dec, vv, force, dec)
        for i, it in enumerate(singles):
            a, amu = it.advance(200 * ns[i], vv, force, ns[i])
            scale = np.abs(a).max(axis=0) + 1e-300
            assert np.all(np.abs(a - out[:, i, :]) <= 1e-11 * scale), (vv, force, i)
            assert np.allclose(amu, mu[:, i], rtol=0, atol=1e-12)
    assert bk.method is T.Method.ETD4
    bk.set_params(Bank(tuple("abcd"), modes[::-1]))
    out, _ = bk.advance(30 * dec, 2.5, 100.0, dec)
    assert np.all(np.isfinite(out))


def test_etd_bank_divergence_names_the_mode(paper):
    """An unstable mode that blows up under ETD in a bank (beside a damped, stable one):
    DivergenceError names it (the exact rule, replayed lane by lane), the other mode keeps a
    finite state, and the samples before are returned."""
    from brake_squeal.bank import Bank
    unstable = paper.replace(mu_k=0.0, mu_s=0.9)          # linear and unstable, undamped
    bank = Bank(("ok", "bad"), (unstable.replace(c1=5000.0, c2=5000.0), unstable))
    bk = T.BankIntegrator(bank, 24, method="etd4")
    with pytest.raises(DivergenceError) as exc:
        bk.advance(30000 * 3, 2.5, 100.0, 3)               # 'bad' blows up within ~25 ms
    assert exc.value.mode == 1 and exc.value.mode_name == "bad"
    states, _mu = exc.value.result
    assert states.shape[0] > 0 and np.all(np.isfinite(states))
    assert np.all(np.isfinite(bk.state[0]))
