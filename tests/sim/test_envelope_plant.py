"""The plant over the envelope: ambient pressure and temperature in e3..e9, accessory load profiles, stall limit."""

import math

import numpy as np
import pytest
from idlemon.simbench import envelope as EN
from idlemon.simbench import params as P
from idlemon.simbench import plant
from idlemon.simbench import scenarios as S


def test_paper_ambient_changes_no_factor():
    # the mechanism that keeps every paper run bit-identical: each factor exactly 1, the pumping change exactly 0
    amb = np.empty(plant.NAMB)
    plant.ambient(S.P_AMB_KPA, P.T0, amb)
    assert amb[plant.AMB_PA] == P.P0 and amb[plant.AMB_KTHR] == P.K_THR and amb[plant.AMB_A5] == P.A5
    assert amb[plant.AMB_A6] == P.A6 and amb[plant.AMB_PUMP] == 0.0 and amb[plant.AMB_KTA] == P.KAPPA * P.T0
    assert plant.equilibrium(3.0, 1.01, 0.0) == plant.equilibrium_at(3.0, 1.01, 0.0, amb)


def test_standard_atmosphere():
    assert S.pressure_at_altitude(0.0) == pytest.approx(101.325)
    assert S.pressure_at_altitude(2000.0) == pytest.approx(79.50, abs=0.01)
    assert S.pressure_at_altitude(2500.0) == pytest.approx(74.68, abs=0.01)
    sc = S.from_args(altitude=1234.0)
    assert EN.altitude_of(sc)[0] == pytest.approx(1234.0, abs=1e-6)


def _psi_ref(pr, k=P.KAPPA):
    """Textbook compressible flow function of an orifice, per unit of upstream p / sqrt(R T)."""
    crit = (2 / (k + 1)) ** (k / (k - 1))
    if pr <= crit:
        return math.sqrt(k) * (2 / (k + 1)) ** ((k + 1) / (2 * (k - 1)))
    return math.sqrt(2 * k / (k - 1) * (pr ** (2 / k) - pr ** ((k + 1) / k)))


@pytest.mark.parametrize("pr", [0.53, 0.6, 0.75, 0.9, 0.99])
def test_subsonic_valve_flow_is_the_textbook_flow_function(pr):
    assert plant._subsonic(pr * 8e4, 8e4) == pytest.approx(_psi_ref(pr) / _psi_ref(0.1), rel=1e-12)
    assert plant._subsonic(plant.PR_CRIT * 8e4, 8e4) == pytest.approx(1.0, abs=1e-12)  # continuous at choking
    assert plant._subsonic(8e4, 8e4) == 0.0


@pytest.mark.parametrize(("altitude", "ambient_c", "load"), [(2500.0, -20.0, 0.0), (2000.0, 40.0, 20.0),
                                                               (2500.0, 40.0, 70.0)])  # fmt: skip
def test_steady_idle_satisfies_e3_e4_e7_e9_at_the_ambient(altitude, ambient_c, load):
    # a noise-free warm run held at 800 rpm; its steady state checked against the equations written out here
    acc = [S.Accessory(load, 0.0)] if load else []
    sc = S.from_args(cold=0.0, noise=0.0, duration=8.0, altitude=altitude, ambient_c=ambient_c, accessories=acc)
    b = plant.simulate_batch(sc.table, keep_truth=True)
    assert np.abs(b.n - 800.0).max() < 1e-6  # the run starts in its own equilibrium
    pa, ta = sc.table[0, S.COL_P_AMB] * 1e3, ambient_c + 273.15
    pm, th, tm = b.pm[0, -1] * 1e3, b.theta[0, -1], b.tm[0, -1]
    assert tm == pytest.approx(ta, abs=1e-6)  # e5: the manifold settles at the ambient temperature
    area = math.sqrt(P.A1 * th * th + P.A2 * th + P.A3)
    pr = pm / pa
    flow = area * pa / math.sqrt(P.R * ta) * _psi_ref(pr)  # e3 at the ambient
    port = P.VD * 800.0 / (120.0 * P.R * ta) * (P.A4 * pm - P.A5 * pa / P.P0)  # e4, residual gas at ~pa
    assert flow == pytest.approx(port, rel=1e-6)
    t_ind = P.G * (P.A6 * pm * P.T0 / ta + P.A7) + P.VD / (4 * math.pi) * (P.P0 - pa)  # e7 + pumping at ~pa
    assert t_ind == pytest.approx(P.F0 + P.F1 * 800 + P.F2 * 800**2 + load, abs=1e-6)  # e9
    if load == 70.0:
        assert pr > plant.PR_CRIT  # this case exercises the subsonic branch


def test_altitude_opens_the_valve_and_lowers_the_idle_map():
    rows = [S.from_args(cold=0.0, noise=0.0, duration=5.0, altitude=h).table[0] for h in (0.0, 2500.0)]
    b = plant.simulate_batch(np.array(rows), keep_truth=True)
    assert b.theta[1, -1] - b.theta[0, -1] == pytest.approx(0.81, abs=0.01)  # 3.7 x the valve fault
    assert b.pm[1, -1] - b.pm[0, -1] == pytest.approx(-2.31, abs=0.01)  # less pumping work, kPa


def test_accessory_profiles_add_up_as_specified():
    acc = [S.Accessory(15.0, 20.0, off=60.0),  # a step on, a drop off
           S.Accessory(10.0, 30.0, rise=2.0, off=50.0, fall=1.5),  # ramps
           S.Accessory(8.0, 0.0, off=40.0)]  # from key-on, dropped  # fmt: skip
    sc = S.from_args(cold=0.3, duration=70.0, accessories=acc)
    b = plant.simulate_batch(sc.table, keep_truth=True)
    ref = np.array([S.accessory_torque(sc.table[0], t) for t in b.t])
    assert np.array_equal(b.load[0], ref)
    assert ref[np.searchsorted(b.t, 31.0)] == pytest.approx(15.0 + 5.0 + 8.0)
    assert ref[np.searchsorted(b.t, 51.0)] == pytest.approx(15.0 + 10.0 / 3.0)


def test_a_key_on_accessory_is_carried_from_the_start():
    sc = S.from_args(cold=0.0, noise=0.0, duration=6.0, accessories=[S.Accessory(20.0, 0.0)])
    b = plant.simulate_batch(sc.table, keep_truth=True)
    assert np.abs(b.n - 800.0).max() < 1e-6 and b.load[0, 0] == 20.0


def test_step_limit_and_the_envelope_stays_below_it():
    # measured: docs/plant.md; a step of the limit passes, 0.25 Nm more stalls the engine
    assert EN.step_limit() == EN.STEP_LIMIT_NM
    worst = EN.step_limit(altitude=2500.0, ambient_c=40.0)
    assert worst == EN.STEP_LIMIT_WORST_NM
    assert EN.ACC_NM[1] < worst  # no accessory step of the population can stall the engine alone
    assert EN.step_limit(rise_s=1.0) > 3 * EN.STEP_LIMIT_NM  # ramped on over 1 s, the engine takes far more


def test_rk4_at_5ms_stays_accurate_over_the_envelope():
    # 2,500 m, 40 degC, cold, a heavy load on a ramp (the valve leaves choking) and steps on top of it
    acc = [S.Accessory(25.0, 5.0, rise=1.0), S.Accessory(25.0, 12.0, off=25.0), S.Accessory(20.0, 18.0, off=30.0)]
    sc = S.from_args(cold=1.0, noise=0.0, duration=35.0, altitude=2500.0, ambient_c=40.0, accessories=acc)
    coarse = plant.simulate_batch(sc.table, keep_truth=True, nsub=1)
    fine = plant.simulate_batch(sc.table, keep_truth=True, nsub=10)
    assert (coarse.pm / sc.table[0, S.COL_P_AMB]).max() > plant.PR_CRIT
    # measured 0.15 rpm and 4.3 Pa at the 25 Nm step's dip to 392 rpm (paper runs: 0.012 rpm, 0.32 Pa); the
    # bounds are well under the sensor noise (4.01 rpm, 31.7 Pa)
    assert np.abs(coarse.n - fine.n).max() < 0.5
    assert np.abs(coarse.pm - fine.pm).max() * 1e3 < 10.0
