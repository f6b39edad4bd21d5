"""The plant's acceptance checks (docs/plant.md): equilibrium, accuracy, step response, noise, fault signatures."""

import numpy as np
import pytest
from idlemon.simbench import params as P
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S


def _window(b, t0, t1):
    return slice(np.searchsorted(b.t, t0), np.searchsorted(b.t, t1))


def test_nominal_equilibrium():
    pm, m, th = plant.equilibrium(0.0, 1.0, 0.0)
    assert pm == pytest.approx(22_462.0, rel=1e-3)
    assert m * 1e3 == pytest.approx(0.7617, abs=5e-4)
    assert th == pytest.approx(4.935, abs=0.02)


def test_warm_idle_holds_equilibrium_without_noise():
    sc = S.from_args(cold=0.0, noise=0.0, duration=10.0)
    b = plant.simulate_batch(sc.table, keep_truth=True)
    assert np.abs(b.n - 800.0).max() < 1e-6
    assert np.abs(b.pm - 22.462).max() < 0.03
    assert np.abs(b.tm - 298.0).max() < 1e-6


def test_rk4_at_5ms_matches_a_fine_reference():
    sc = S.named("fig3-faulty")
    sc.table[0, S.COL_NOISE] = 0.0
    coarse = plant.simulate_batch(sc.table, keep_truth=True, nsub=1)
    fine = plant.simulate_batch(sc.table, keep_truth=True, nsub=10)  # 0.5 ms
    assert np.abs(coarse.n - fine.n).max() < 0.05
    assert np.abs(coarse.pm - fine.pm).max() * 1e3 < 1.0


def test_10nm_step_response_warm():
    sc = S.from_args(cold=0.0, noise=0.0, load_pulses=[(10.0, 30.0)], duration=40.0)
    b = plant.simulate_batch(sc.table, keep_truth=True)
    on = b.n[0, _window(b, 10.0, 30.0)]
    assert 640.0 <= on.min() <= 690.0
    outside = np.nonzero(np.abs(on - 800.0) > 5.0)[0]
    assert (outside[-1] + 1) * P.TS <= 3.0
    assert b.n[0].min() > 500.0
    steady = _window(b, 28.0, 30.0)
    before = _window(b, 8.0, 10.0)
    assert b.theta[0, steady].mean() == pytest.approx(5.415, abs=0.01)
    assert b.theta[0, steady].mean() - b.theta[0, before].mean() == pytest.approx(0.48, abs=0.01)
    assert b.pm[0, steady].mean() - b.pm[0, before].mean() == pytest.approx(2.878, rel=0.01)


def test_noise_levels_match_the_paper_snr():
    sc = S.from_args(cold=0.0, seed=7, duration=60.0)
    b = plant.simulate_batch(sc.table, keep_truth=True)
    assert b.y2[0].std() == pytest.approx(4.0, abs=0.2)
    assert (b.y1[0] - b.pm[0]).std() * 1e3 == pytest.approx(31.7, rel=0.03)
    assert 20 * np.log10(22.462 / ((b.y1[0] - b.pm[0]).std())) == pytest.approx(57.0, abs=0.3)


def test_fault_signatures():
    pre, post = (3.0, 9.9), (35.0, 40.0)

    def delta(b, arr):
        return arr[0, _window(b, *post)].mean() - arr[0, _window(b, *pre)].mean()

    b = plant.simulate_batch(S.from_args(cold=0.0, noise=0.0, duration=40.0, valve_fault_at=10.0).table, True)
    assert delta(b, b.theta) == pytest.approx(-0.219, abs=0.005)
    assert abs(delta(b, b.pm)) * 1e3 < 5.0
    b = plant.simulate_batch(S.from_args(cold=0.0, noise=0.0, duration=40.0, pressure_fault_at=10.0).table, True)
    assert delta(b, b.y1) == pytest.approx(1.797, abs=1e-3)
    assert abs(delta(b, b.theta)) < 1e-3


def test_cold_start_friction_decays_linearly_to_nominal_in_60s():
    b = plant.simulate_batch(S.from_args(cold=1.0, noise=0.0, duration=70.0).table, keep_truth=True)
    tfd = b.tfd[0]
    assert tfd[0] == pytest.approx(0.30 * 34.0 * (1 - 2.0 / 60), rel=0.01)
    assert tfd[np.searchsorted(b.t, 31.0)] == pytest.approx(0.30 * 34.0 * (1 - 31.0 / 60), rel=0.01)
    assert np.abs(tfd[b.t >= 60.0]).max() < 1e-9
    assert np.all(np.diff(tfd) <= 1e-9)


def test_linear_model_replay_once_warm():
    """The paper's linear model on the plant's own inputs stays close once warm (its Figure 6)."""
    sc = S.named("fig3-healthy")
    sc.table[0, S.COL_NOISE] = 0.0
    b = plant.simulate_batch(sc.table, keep_truth=True)
    lin = plant.PAPER_LINEAR
    a, bb, e, c = lin["A"], lin["B"], lin["E"][:, 0], lin["C"]
    x = np.linalg.solve(c, [b.pm[0, 0] * 1e3, b.n[0, 0]])
    pm_lin = np.empty(b.t.size)
    n_lin = np.empty(b.t.size)
    h = P.TS / 10
    for k in range(b.t.size):
        pm_lin[k], n_lin[k] = c @ x
        u = bb @ [b.theta[0, k], 1.0] + e * b.tfd[0, k]
        for _ in range(10):  # RK4 of a linear system with the input held
            k1 = a @ x + u
            k2 = a @ (x + h / 2 * k1) + u
            k3 = a @ (x + h / 2 * k2) + u
            k4 = a @ (x + h * k3) + u
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    warm = b.t >= 62.0
    assert np.sqrt(np.mean((n_lin[warm] - b.n[0, warm]) ** 2)) < 5.0
    assert np.sqrt(np.mean((pm_lin[warm] - b.pm[0, warm] * 1e3) ** 2)) < 100.0
