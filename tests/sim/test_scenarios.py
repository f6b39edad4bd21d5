"""The paper's data sets and the validation of scenario rows."""

import math

import numpy as np
import pytest
from idlemon.simbench import scenarios as S

from idlemon.errors import ConfigError


def test_validation_test_set_follows_the_paper():
    sc = S.validation_test_set(seed=0, n_runs=2000)
    tab = sc.table
    assert tab.shape == (2000, S.NCOL) and sc.meta["n_validation"] == 1000
    n_pulses = np.isfinite(tab[:, S.COL_ON1]).astype(int) + np.isfinite(tab[:, S.COL_ON2])
    assert set(np.unique(n_pulses)) == {1, 2}
    n_faults = np.isfinite(tab[:, S.COL_T_VALVE]).astype(int) + np.isfinite(tab[:, S.COL_T_PRESS])
    counts = np.bincount(n_faults, minlength=3)
    assert all(600 < c < 730 for c in counts)  # 1/3 each
    onsets = tab[:, [S.COL_T_VALVE, S.COL_T_PRESS]]
    fin = onsets[np.isfinite(onsets)]
    assert fin.min() >= 2.0 and fin.max() <= 115.0
    assert tab[:, [S.COL_ON1, S.COL_ON2]][np.isfinite(tab[:, [S.COL_ON1, S.COL_ON2]])].min() >= 2.0
    two = n_pulses == 2
    assert np.all(tab[two, S.COL_OFF1] < tab[two, S.COL_ON2])  # pulses do not overlap
    assert np.all(tab[:, S.COL_OFF1][np.isfinite(tab[:, S.COL_OFF1])] <= 120.0)
    both = n_faults == 2
    valve_first = tab[both, S.COL_T_VALVE] < tab[both, S.COL_T_PRESS]
    assert 0.35 < valve_first.mean() < 0.65  # random order
    assert len(np.unique(tab[:, S.COL_SEED])) == 2000


def test_sets_are_reproducible_from_their_seed():
    assert np.array_equal(S.validation_test_set(5, 20).table, S.validation_test_set(5, 20).table)
    assert not np.array_equal(S.validation_test_set(5, 20).table, S.validation_test_set(6, 20).table)
    assert np.array_equal(S.training_set(1, 10).table, S.training_set(1, 10).table)


def test_training_set_classes_and_constant_load():
    sc = S.training_set(seed=0, n_per_class=800)
    assert len(sc) == 3200
    for cls in range(4):
        rows = sc.table[sc.label == cls]
        assert rows.shape[0] == 800
        assert np.all(np.isfinite(rows[:, S.COL_T_VALVE]) == (cls in (1, 3)))
        assert np.all(np.isfinite(rows[:, S.COL_T_PRESS]) == (cls in (2, 3)))
        loaded = np.isfinite(rows[:, S.COL_ON1])
        assert loaded.sum() == 400
        assert np.all(rows[loaded, S.COL_ON1] == 2.0) and np.all(np.isinf(rows[loaded, S.COL_OFF1]))
        faults = rows[:, [S.COL_T_VALVE, S.COL_T_PRESS]]
        assert np.all(faults[np.isfinite(faults)] == 2.0)


def test_named_fig3_cases():
    f = S.named("fig3-faulty").table[0]
    assert f[S.COL_T_VALVE] == 20.0 and f[S.COL_T_PRESS] == 80.0
    assert (f[S.COL_ON1], f[S.COL_OFF1], f[S.COL_ON2], f[S.COL_OFF2]) == (40.0, 60.0, 75.0, 90.0)
    assert f[S.COL_Z] == 1.0
    h = S.named("fig3-healthy").table[0]
    assert math.isinf(h[S.COL_T_VALVE]) and math.isinf(h[S.COL_T_PRESS])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"duration": -1.0}, "duration"),
        ({"valve_fault_at": 130.0}, "valve_fault_at"),
        ({"pressure_fault_at": -1.0}, "pressure_fault_at"),
        ({"valve_fault_at": math.nan}, "valve_fault_at"),
        ({"cold": 1.5}, "cold"),
        ({"load_pulses": [(50.0, 40.0)]}, "load_pulses"),
        ({"load_pulses": [(1, 2), (3, 4), (5, 6)]}, "load_pulses"),
        ({"seed": -3}, "seed"),
    ],
)
def test_bad_settings_name_the_field(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        S.from_args(**kwargs)
    assert exc.value.field == field
    assert str(exc.value).startswith(field)


def test_unknown_scenario_name():
    with pytest.raises(ConfigError, match="unknown scenario 'nope'"):
        S.named("nope")


def test_toml_scenario(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('seed = 4\ncold = 0.5\nvalve_fault_at = 30.0\nload_pulses = [[40.0, 60.0]]\nduration = 90.0\n')
    row = S.from_toml(p).table[0]
    assert (row[S.COL_SEED], row[S.COL_Z], row[S.COL_T_VALVE], row[S.COL_ON1], row[S.COL_DURATION]) == (
        4, 0.5, 30.0, 40.0, 90.0)  # fmt: skip
    p.write_text("colder = 1\n")
    with pytest.raises(ConfigError, match="colder"):
        S.from_toml(p)
    p.write_text('cold = "x"\n')
    with pytest.raises(ConfigError, match="cold"):
        S.from_toml(p)
    p.write_text("seed = [\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        S.from_toml(p)
