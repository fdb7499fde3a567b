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
    def both(pv, v, force, h, s, table, signed):
        k = K._coeffs(pv, v, force)
        K._step_table(table, 0, 1, pv, h, k)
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


def _one_step_both(p, v, force, h, s):
    from brake_squeal import transient_kernels as K
    return _both_steps()(K.param_vector(p), float(v), float(force), float(h),
                         np.asarray(s, dtype=float), np.full(K.TABLE_ROWS, np.nan),
                         p.friction_law == "signed")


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


def test_kept_table_is_the_fresh_one_bit_for_bit(paper):
    """rk4_blocks with its table kept across calls (and across inputs, rebuilt when the
    parameters or the step change) gives rk4_segments' results bit for bit."""
    from brake_squeal import transient_kernels as K
    pv, dt = K.param_vector(paper), T.default_dt(paper)
    table = np.full(K.TABLE_ROWS, np.nan)
    for pv_i, dt_i, v, force in [(pv, dt, 2.5, 100.0), (pv, dt, 1.0, 60.0), (pv, dt * 0.5, 1.0, 60.0),
                                 (K.param_vector(paper.replace(k1=2.2e9)), dt, -2.0, 100.0)]:
        runs = []
        for tab in (table, None):
            st, out, mu = np.zeros(4), np.empty((60, 4)), np.empty(60)
            args = (st, pv_i, dt_i, np.array([v]), np.array([force]), np.array([300]), 5, 0, out, mu)
            r = K.rk4_blocks(*args, tab) if tab is not None else K.rk4_segments(*args)
            runs.append((r, st.copy(), out[:r[0]].copy(), mu[:r[0]].copy()))
        (ra, sa, oa, ma), (rb, sb, ob, mb) = runs
        assert ra == rb and np.array_equal(sa, sb) and np.array_equal(oa, ob) and np.array_equal(ma, mb)
