"""The closed loop on the adaptive method (``simulation.method = "adaptive"``, the default) against independent answers.

References, each independent of the default run:

- the same method at rtol 1e-11 (`TIGHT_RTOL`);
- SciPy's LSODA at rtol 1e-10 on the same CasADi right-hand side (a second, independent
  integrator): the log from its dense output, the peaks from its dense output (`LSODA_POINTS`
  per step) and at every x2 = 0 crossing, located as a solve_ivp event: there the laws' b(x)
  = sigma + |x'B| has its kink and u its cusp (the sub-nanosecond spike with Delta A, Delta B);
- `scipy.linalg.expm` for the linear plant, exact zero-order hold for the sampled linear loop,
  and the exact peak of e(t) found by a bounded scalar search on the exact solution.

Horizons. The six continuous paper scenarios run the full 0.2 s against the tight run and the
first `LSODA_HORIZON` s against LSODA (LSODA needs ~2 s of Python callbacks per 10 ms here). The
shipped sampled-data designs (lqr-qismc, place-qismc, ts = 1e-5) are chaotic: two references of
the same method at rtol 1e-11 and 1e-12 part by 1e-4 after 26 ms (lqr) and 3.1 ms (place; it is
the dead zone: without it the two agree to 1e-2 over 0.2 s), so they are compared over
`SAMPLED_HORIZONS`, where every reference agrees with every other.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize

from hgdctl.app.cli import main
from hgdctl.campaigns.runner import run_sample
from hgdctl.campaigns.store import STEP_COLUMNS
from hgdctl.config.build import closed_loop
from hgdctl.config.campaigning import draw
from hgdctl.config.design import Design, DesignError, load_design
from hgdctl.control.controller import zoh
from hgdctl.sim.adaptive import LAW_OUTPUTS, PLANT_OUTPUTS
from hgdctl.sim.metrics import KEYS, Metrics, metrics, regulation_metrics, with_true_peaks
from hgdctl.sim.rkresult import Peaks

#: Default metrics vs a tight reference (relative): sums, integrals, means.
METRIC_RTOL = 1e-4
#: Default extremum metrics (overshoot, max|u|, max|u_cmd|) vs a tight reference (relative).
PEAK_RTOL = 1e-3
#: The two references agree with each other to this (relative; peaks: `PEAK_AGREE`).
REF_AGREE = 1e-6
PEAK_AGREE = 1e-5
#: Tolerance of the same-method reference.
TIGHT_RTOL, TIGHT_ATOL = 1e-11, 1e-13
#: LSODA reference: tolerances, horizon of the continuous scenarios (s), dense-output points per step.
LSODA_RTOL, LSODA_ATOL = 1e-10, 1e-13
LSODA_HORIZON = 0.01
LSODA_POINTS = 4
#: Sampled-data LSODA reference: dense-output points per sample period for the peaks of e.
LSODA_SAMPLE_POINTS = 32
#: Sampled-data designs: (design, horizon vs the tight run, horizon vs LSODA) in s (chaotic beyond, see above).
SAMPLED_HORIZONS = [
    ("lqr-qismc", 0.015, 0.005),
    ("place-qismc", 0.002, 0.002),
    ("drive-48v", 0.02, 0.01),
    ("drive-48v-encoders", 0.02, 0.01),  # quantized readings: over the transient (README, Encoders)
]
#: Linear plant vs expm: relative to each state's peak, at the default rtol (3e-7) and at rtol 1e-10.
EXPM_RTOL_DEFAULT = 2e-6
EXPM_RTOL_TIGHT = 1e-9
#: Sampled linear loop vs exact ZOH at the default tolerances (one step per sample).
ZOH_RTOL = 1e-8
#: Exact peak of e on the linear plant vs the true peak at the default rtol (relative).
LINEAR_PEAK_RTOL = 1e-6
#: Tolerance proportionality on the linear plant: fitted slope of log(error) against log(rtol).
SLOPE, SLOPE_TOL = 1.0, 0.2
#: Sweep: every metric's error at rtol 1e-9 is at least this many times smaller than at 1e-5.
SWEEP_GAIN = 10.0
#: Peaks do not depend on the log period (the log never shortens a step): relative.
LOG_PERIOD_RTOL = 1e-9

PEAK_KEYS = ("max_overshoot", "max_abs_u", "max_abs_u_cmd")
CONTINUOUS = [(kind, unc) for kind in ("qismc", "ismc", "smc") for unc in (False, True)]
LINEAR = ["plant.friction=false", 'plant.backlash="none"', "plant.uncertainty=false", 'controller.kind="none"']


def _paper(kind: str, unc: bool, *extra: str) -> Design:
    return load_design(f"designs/paper-{kind}.toml", [f"plant.uncertainty={str(unc).lower()}", *extra])


def _rel(a: float, b: float) -> float:
    return 0.0 if a == b else abs(a - b) / max(abs(b), 1e-300)


def _errors(a: Metrics, b: Metrics) -> dict[str, float]:
    return {k: _rel(getattr(a, k), getattr(b, k)) for k in KEYS}


def _assert_close(a: Metrics, b: Metrics, rtol: float, peak_rtol: float, what: str) -> None:
    for k, err in _errors(a, b).items():
        tol = peak_rtol if k in PEAK_KEYS else rtol
        assert err <= tol, (what, k, getattr(a, k), getattr(b, k), err)


# -- independent references -----------------------------------------------------------------------
def _lsoda_continuous(cl) -> tuple[Metrics, float]:  # noqa: ANN001 - ClosedLoop
    """Metrics of the continuous loop by LSODA on cl.rhs; also the time of the largest |u|."""
    sim, n = cl.simulation, cl.n
    p = cl.parameters
    x0 = np.array(sim.x0)
    w0 = np.r_[x0, cl.z0(x0, p), 0.0, 0.0]
    n_log = round(sim.horizon / sim.log_period)
    assert not np.any(cl.plant.disturbance_sequence(n_log, sim.log_period))  # d = 0: a constant parameter
    pe = np.r_[p, np.zeros(cl.plant.nd)]
    out = cl.adaptive_path().engine.outputs  # (w, pe) -> the loop's outputs, concatenated

    def crossing(_t: float, w: np.ndarray) -> float:
        return w[1]  # x2 = 0: x'B = 0, the kink of b(x)

    sol = scipy.integrate.solve_ivp(
        lambda _t, w: np.asarray(cl.rhs(w, pe)).ravel(),
        (0.0, sim.horizon),
        w0,
        method="LSODA",
        rtol=LSODA_RTOL,
        atol=LSODA_ATOL,
        dense_output=True,
        events=crossing,
    )
    assert sol.success
    tl = np.arange(n_log + 1) * sim.log_period
    Wl = sol.sol(tl)
    Wl[:, 0], Wl[:, -1] = w0, sol.y[:, -1]
    t_in = [np.linspace(sol.t[i], sol.t[i + 1], LSODA_POINTS + 2)[1:-1] for i in range(sol.t.size - 1)]
    inner = [sol.sol.interpolants[i](t) for i, t in enumerate(t_in)]
    times = np.concatenate([*t_in, sol.t, sol.t_events[0], tl])
    W = np.hstack([*inner, sol.y, sol.y_events[0].T.reshape(w0.size, -1), Wl])
    Y = np.array(out.map(W.shape[1])(W, pe))
    names = (*LAW_OUTPUTS, *PLANT_OUTPUTS)
    peaks = Peaks(names, Y.max(axis=1), Y.min(axis=1), np.zeros(len(names)), np.zeros(len(names)), LSODA_POINTS)
    Yl = np.array(out.map(tl.size)(Wl, pe))
    u, u_cmd, e = Yl[names.index("u")], Yl[names.index("u_cmd")], Yl[names.index("e")]
    m = regulation_metrics(tl, e, u, Wl[n + 1, -1], Wl[n + 2, -1], sim.log_period, u_cmd)
    t_peak = float(times[np.argmax(np.abs(Y[0]))])
    return with_true_peaks(m, peaks, float(e[0])), t_peak


def _lsoda_sampled(cl) -> Metrics:  # noqa: ANN001 - ClosedLoop
    """Metrics of the sampled-data loop: the controller's step every ts, LSODA on cl.plant_rhs in between."""
    sim, n = cl.simulation, cl.n
    p = cl.parameters
    pp, pc = p[: cl.n_plant], p[cl.n_plant :]
    x0 = np.array(sim.x0)
    n_log, m = round(sim.horizon / sim.log_period), round(sim.log_period / sim.ts)
    assert not np.any(cl.plant.disturbance_sequence(n_log, sim.log_period))
    output = cl.plant.output_function()
    x, z = np.r_[x0, 0.0, 0.0], cl.z0(x0, p)
    if cl.measured is not None:  # encoders and an estimator: the loop's own symbolic measured step
        V = cl.noise()
        z = np.r_[cl.measured_start(x0, p, V)]

        def step(xk, zk, k):  # noqa: ANN001, ANN202
            out = cl.measured_step(xk, zk, pc, V[k])
            return float(out[0]), np.array(out[1]).ravel(), float(out[5])
    else:

        def step(xk, zk, k):  # noqa: ANN001, ANN202
            u, z_next, _, _, _, u_cmd = (float(v) for v in cl.controller.step_function(xk, zk, pc))
            return u, z_next, u_cmd

    logged, us, ucs, es = [], [], [], []
    for k in range(n_log * m + 1):
        u, z_next, u_cmd = step(x[:n], z, k)
        us.append(u)
        ucs.append(u_cmd)
        if k % m == 0:
            logged.append((x.copy(), u, u_cmd))
        if k == n_log * m:
            break
        q = np.r_[pp, np.zeros(cl.plant.nd), u]
        sol = scipy.integrate.solve_ivp(
            lambda _t, w, q=q: np.asarray(cl.plant_rhs(w, q)).ravel(),
            (0.0, sim.ts),
            x,
            method="LSODA",
            rtol=LSODA_RTOL,
            atol=LSODA_ATOL,
            dense_output=True,
        )
        assert sol.success
        tt = np.linspace(0.0, sim.ts, LSODA_SAMPLE_POINTS + 2)
        es.append(np.array(output.map(tt.size)(sol.sol(tt)[:n])).ravel())
        x, z = sol.y[:, -1], z_next
    X = np.array([row[0] for row in logged]).T
    e = np.array(output.map(X.shape[1])(X[:n])).ravel()
    u, u_cmd = np.array([row[1] for row in logged]), np.array([row[2] for row in logged])
    tl = np.arange(n_log + 1) * sim.log_period
    allu, allc, alle = np.array(us), np.array(ucs), np.concatenate([*es, e])
    mx, mn = np.array([allu.max(), allc.max(), alle.max()]), np.array([allu.min(), allc.min(), alle.min()])
    peaks = Peaks(("u", "u_cmd", "e"), mx, mn, np.zeros(3), np.zeros(3), LSODA_SAMPLE_POINTS)
    mm = regulation_metrics(tl, e, u, X[n, -1], X[n + 1, -1], sim.log_period, u_cmd)
    return with_true_peaks(mm, peaks, float(e[0]))


# -- default settings vs tight references ------------------------------------------------------------
@pytest.mark.parametrize(("kind", "unc"), CONTINUOUS, ids=[f"{k}-{'unc' if u else 'nom'}" for k, u in CONTINUOUS])
def test_paper_scenarios_at_default_settings_match_the_same_method_at_rtol_1e_11(kind: str, unc: bool) -> None:
    cl = closed_loop(_paper(kind, unc))
    a, b = cl.run(), cl.run(rtol=TIGHT_RTOL, atol=TIGHT_ATOL)
    assert a.status == b.status == "ok" and a.method == "adaptive" and a.time[-1] == pytest.approx(0.2)
    _assert_close(metrics(a), metrics(b), METRIC_RTOL, PEAK_RTOL, (kind, unc))


@pytest.mark.parametrize(("name", "horizon", "_"), SAMPLED_HORIZONS, ids=[s[0] for s in SAMPLED_HORIZONS])
def test_sampled_designs_at_default_settings_match_the_same_method_at_rtol_1e_11(
    name: str, horizon: float, _: float
) -> None:
    cl = closed_loop(load_design(f"designs/{name}.toml", [f"simulation.horizon={horizon}"]))
    assert cl.simulation.ts > 0
    a, b = cl.run(), cl.run(rtol=TIGHT_RTOL, atol=TIGHT_ATOL)
    assert a.status == b.status == "ok"
    assert a.stats.controller_evaluations == round(horizon / cl.simulation.ts) + 1
    _assert_close(metrics(a), metrics(b), METRIC_RTOL, PEAK_RTOL, name)


@pytest.mark.parametrize(("kind", "unc"), CONTINUOUS, ids=[f"{k}-{'unc' if u else 'nom'}" for k, u in CONTINUOUS])
def test_paper_scenarios_at_default_settings_match_lsoda(kind: str, unc: bool) -> None:
    """First LSODA_HORIZON s (the transient, the first overshoot, max|u| and, with Delta A, Delta B, the spike)."""
    cl = closed_loop(_paper(kind, unc, f"simulation.horizon={LSODA_HORIZON}"))
    ref, t_peak = _lsoda_continuous(cl)
    a, b = cl.run(), cl.run(rtol=TIGHT_RTOL, atol=TIGHT_ATOL)
    _assert_close(metrics(a), ref, METRIC_RTOL, PEAK_RTOL, (kind, unc, "default vs LSODA"))
    _assert_close(metrics(b), ref, REF_AGREE, PEAK_AGREE, (kind, unc, "rtol 1e-11 vs LSODA"))
    if kind == "qismc":  # SMC and ISMC have two peaks of |u| within 3e-6 relative of each other
        i = a.peaks.names.index("u")
        t_ours = a.peaks.t_max[i] if a.peaks.maximum[i] >= -a.peaks.minimum[i] else a.peaks.t_min[i]
        assert t_ours == pytest.approx(t_peak, abs=1e-6)  # the same swing (a smooth peak's time is flat to ~3e-7 s)


@pytest.mark.parametrize(("name", "_", "horizon"), SAMPLED_HORIZONS, ids=[s[0] for s in SAMPLED_HORIZONS])
def test_sampled_designs_at_default_settings_match_lsoda(name: str, _: float, horizon: float) -> None:
    cl = closed_loop(load_design(f"designs/{name}.toml", [f"simulation.horizon={horizon}"]))
    ref = _lsoda_sampled(cl)
    _assert_close(metrics(cl.run()), ref, METRIC_RTOL, PEAK_RTOL, (name, "default vs LSODA"))
    _assert_close(metrics(cl.run(rtol=TIGHT_RTOL, atol=TIGHT_ATOL)), ref, REF_AGREE, PEAK_AGREE, (name, "tight"))


def test_the_spike_with_delta_a_delta_b_is_a_true_peak_at_an_x2_crossing() -> None:
    """With Delta A, Delta B the law's u dips to about -1.17e7 V where x2 crosses 0 near t = 4.63e-4 s
    (b(x) = sigma + |x'B| falls to sigma): the true peak finds it, the 1e-4 s log cannot."""
    cl = closed_loop(_paper("qismc", True))
    r = cl.run()
    i = r.peaks.names.index("u")
    assert r.peaks.minimum[i] < -1.1e7 and r.peaks.t_min[i] == pytest.approx(4.6295e-4, abs=1e-8)
    assert np.max(np.abs(r.u)) < 3e5  # the logged samples miss it
    rk4 = metrics(cl.run(method="rk4"))  # peaks from the log, as before
    assert rk4.peaks == "log" and rk4.max_abs_u < 3e5 and metrics(r).max_abs_u > 1e7


# -- linear plant: exact answers ------------------------------------------------------------------------
def test_linear_plant_matches_expm_and_its_exact_peak() -> None:
    d = Design().replace([*LINEAR, "simulation.horizon=0.02"])
    cl = closed_loop(d)
    acl = cl.plant.A - cl.plant.B @ cl.nominal.K
    x0 = np.array(d.simulation.x0)
    row = cl.plant.output_row().ravel()

    def exact(t: float) -> np.ndarray:
        return scipy.linalg.expm(acl * t) @ x0

    default, tight = cl.run(), cl.run(rtol=1e-10, atol=1e-13)
    want = np.array([exact(t) for t in default.time]).T
    scale = np.max(np.abs(want), axis=1, keepdims=True)
    assert np.max(np.abs(default.states - want) / scale) < EXPM_RTOL_DEFAULT
    assert np.max(np.abs(tight.states - want) / scale) < EXPM_RTOL_TIGHT
    # The exact first peak of e (past zero, opposite to e(0) < 0) by a bounded search around the logged maximum.
    k = int(np.argmax(default.e))
    lo, hi = default.time[max(k - 1, 0)], default.time[k + 1]
    best = scipy.optimize.minimize_scalar(
        lambda t: -row @ exact(t), bounds=(lo, hi), method="bounded", options={"xatol": 1e-12}
    )
    e_peak = -best.fun
    assert metrics(default).max_overshoot == pytest.approx(e_peak, rel=LINEAR_PEAK_RTOL)
    assert np.max(default.e) < e_peak * (1 - 1e-3)  # the 1e-4 s log misses it by more than 0.1 %


def test_tolerance_proportionality_on_the_linear_plant() -> None:
    """Global error against expm ~ rtol^1 (error per unit step control) on the smooth linear loop."""
    d = Design().replace([*LINEAR, "simulation.horizon=0.02"])
    cl = closed_loop(d)
    acl = cl.plant.A - cl.plant.B @ cl.nominal.K
    x0 = np.array(d.simulation.x0)
    rtols = np.array([1e-5, 1e-6, 1e-7, 1e-8, 1e-9])
    errs = []
    for rtol in rtols:
        r = cl.run(rtol=float(rtol))
        want = np.array([scipy.linalg.expm(acl * t) @ x0 for t in r.time]).T
        errs.append(np.max(np.abs(r.states - want) / np.max(np.abs(want), axis=1, keepdims=True)))
    slope = np.polyfit(np.log(rtols), np.log(errs), 1)[0]
    assert abs(slope - SLOPE) < SLOPE_TOL, (slope, errs)


def test_sampled_linear_loop_matches_exact_zoh_one_step_per_sample() -> None:
    ts = 1e-5
    d = Design().replace([*LINEAR, "simulation.horizon=0.02", f"simulation.ts={ts}"])
    cl = closed_loop(d)
    Ad, Bd = zoh(cl.plant.A, cl.plant.B, ts)
    K, m = cl.nominal.K, round(d.simulation.log_period / ts)
    x, want = np.array(d.simulation.x0), []
    for k in range(round(d.simulation.horizon / ts) + 1):
        if k % m == 0:
            want.append(x.copy())
        x = Ad @ x + Bd @ (-K @ x)
    want = np.array(want).T
    r = cl.run()
    assert r.status == "ok"
    assert np.max(np.abs(r.states - want) / np.max(np.abs(want), axis=1, keepdims=True)) < ZOH_RTOL
    # Between samples the held input is smooth: a well-resolved period is one step (after the first few).
    samples = r.stats.controller_evaluations - 1
    assert r.stats.accepted < 1.01 * samples and r.stats.rejected == 0


# -- convergence, limits, independence of the log ----------------------------------------------------------
@pytest.mark.parametrize("unc", [False, True], ids=["nominal", "delta-a-b"])
def test_tolerance_sweep_every_metric_converges(unc: bool) -> None:
    """Paper QISMC, 0.2 s: each metric's error against rtol 1e-11 falls as rtol falls (printed with -s)."""
    cl = closed_loop(_paper("qismc", unc))
    ref = metrics(cl.run(rtol=TIGHT_RTOL, atol=TIGHT_ATOL))
    sweep = {rtol: _errors(metrics(cl.run(rtol=rtol)), ref) for rtol in (1e-5, 1e-6, 3e-7, 1e-7, 1e-8, 1e-9)}
    for rtol, errs in sweep.items():
        print(f"rtol {rtol:g}: " + ", ".join(f"{k} {v:.1e}" for k, v in errs.items() if k in KEYS[:9]))
    for key in ("steady_state_error", "max_overshoot", "sum_u2", "sum_e2", "max_abs_u", "int_u2", "int_e2"):
        coarse, fine = sweep[1e-5][key], sweep[1e-9][key]
        assert fine <= coarse / SWEEP_GAIN, (key, coarse, fine)
        assert sweep[3e-7][key] <= (PEAK_RTOL if key in PEAK_KEYS else METRIC_RTOL), key  # the default


def test_a_run_that_hits_max_steps_says_so_and_is_never_ok(capsys: pytest.CaptureFixture[str]) -> None:
    d = _paper("qismc", False, "simulation.max_attempts=500")
    r = closed_loop(d).run()
    assert r.status == "max-steps" and r.stats.accepted + r.stats.rejected == 500
    assert r.time[-1] < d.simulation.horizon and r.stats.t_end < d.simulation.horizon
    assert main(["simulate", "designs/paper-qismc.toml", "--set", "simulation.max_attempts=500"]) == 1
    assert "max-steps" in capsys.readouterr().out
    # A campaign row keeps the status and the step counts, and no metrics.
    row = run_sample(closed_loop(d), draw(d, 0, 0))
    assert row["status"] == "max-steps" and row["accepted"] + row["rejected"] == 500 and np.isnan(row["int_e2"])


def test_peaks_do_not_depend_on_the_log_period() -> None:
    fine, coarse = (closed_loop(_paper("qismc", True, f"simulation.log_period={lp}")).run() for lp in (1e-4, 1e-3))
    assert fine.stats.accepted == coarse.stats.accepted  # the log never shortens a step
    a, b = metrics(fine), metrics(coarse)
    for key in PEAK_KEYS:
        assert getattr(a, key) == pytest.approx(getattr(b, key), rel=LOG_PERIOD_RTOL), key
    assert a.peaks == b.peaks == "true"
    assert a.sum_e2 == pytest.approx(float(fine.e @ fine.e)) and b.sum_e2 == pytest.approx(float(coarse.e @ coarse.e))
    assert a.sum_e2 != pytest.approx(b.sum_e2, rel=0.5)  # the sums keep the logged-sample definition


def test_result_carries_step_statistics_and_the_command() -> None:
    d = _paper("qismc", False)
    r = closed_loop(d).run()
    st = r.stats
    assert st.t_end == pytest.approx(d.simulation.horizon) and st.accepted > 1000 and 0 < st.rejected_fraction < 0.5
    assert 0 < st.min_step <= st.max_step <= d.simulation.max_step * 1.01 and st.rhs_evaluations >= 6 * st.accepted
    assert r.u_cmd is not None and r.u_cmd.shape == r.u.shape and r.tableau == "tsit5" and r.rtol == 3e-7
    assert "rejected" in r.integration
    rk4 = closed_loop(d.replace(["simulation.horizon=0.002"])).run(method="rk4")
    assert rk4.method == "rk4" and rk4.stats.rejected == 0 and rk4.stats.min_step == rk4.dt > 0
    assert set(STEP_COLUMNS) <= set(run_sample(closed_loop(d), draw(d, 0, 0)))


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("simulation.rtol=0", r"simulation\.rtol: must be in \(0, 1\)"),
        ("simulation.rtol=1.0", r"simulation\.rtol: must be in \(0, 1\)"),
        ("simulation.atol=-1e-9", r"simulation\.atol: must be >= 0"),
        ("simulation.max_step=0", r"simulation\.max_step: must be > 0"),
        ("simulation.max_step=-1e-3", r"simulation\.max_step: must be > 0"),
        ('simulation.method="rk45"', r"simulation\.method: 'rk45' is not one of adaptive, rk4"),
        ('simulation.tableau="rk99"', r"simulation\.tableau: 'rk99' is not one of"),
        ("simulation.dt=1e-6", r"simulation\.dt: a fixed step .* is the RK4 step"),
    ],
)
def test_bad_settings_are_one_line_design_errors_and_exit_2(
    override: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(DesignError, match=message) as info:
        load_design("designs/paper-qismc.toml", [override])
    assert "\n" not in str(info.value)
    assert main(["simulate", "designs/paper-qismc.toml", "--set", override]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "simulation." in err


def test_rk4_stays_available_with_its_step_policy() -> None:
    d = _paper("qismc", False, 'simulation.method="rk4"', "simulation.horizon=0.002")
    r = closed_loop(d).run()
    assert r.method == "rk4" and 0 < r.dt <= 1e-5 and metrics(r).peaks == "log" and r.peaks is None
    fixed = closed_loop(replace(d, simulation=replace(d.simulation, method="adaptive"))).run(dt=1e-7, warn=False)
    assert fixed.method == "rk4" and fixed.dt == pytest.approx(1e-7)  # an explicit dt is a fixed RK4 step
