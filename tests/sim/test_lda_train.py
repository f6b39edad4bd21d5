"""Training of the data-driven detector (simbench/lda_train): frame means, LDA against scikit-learn, the
run-referenced projection, determinism, and the shipped calibration reproduced from its recorded seed."""

from __future__ import annotations

import numpy as np
import pytest
from idlemon.firmware.host import lda_cal
from idlemon.simbench import lda_train as T

sklearn_lda = pytest.importorskip("sklearn.discriminant_analysis")


def test_frame_means_against_a_loop():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 1030))
    got = T.frame_means(a, half=50)
    want = np.array([[a[r, 50 * f : 50 * f + 100].mean() for f in range(1030 // 50 - 1)] for r in range(3)])
    assert got.shape == (3, 19)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(T.half_means(a, 50)[:, :2].mean(axis=1), got[:, 0], atol=1e-12)
    ticks = T.frame_ticks(3, 400, 50)
    assert ticks.tolist() == [499, 549, 599]  # the last sample of frames [400, 500), [450, 550), ...


def _classes(rng, n=4000):
    """Four classes in 2-D with a strongly correlated within-class spread (like the load line)."""
    cov = np.array([[2.4, 0.41], [0.41, 0.074]])
    means = np.array([[24.3, 5.25], [24.3, 5.03], [26.1, 5.25], [26.1, 5.03]])
    x = np.concatenate([rng.multivariate_normal(m, cov, n) for m in means])
    y = np.repeat(np.arange(4), n)
    return x, y


def test_lda_matches_scikit_learn():
    x, y = _classes(np.random.default_rng(1))
    ours = T.fit_lda(x, y)
    sk = sklearn_lda.LinearDiscriminantAnalysis(solver="eigen").fit(x, y)
    for i in range(2):
        a = ours["scalings"][i] / np.linalg.norm(ours["scalings"][i])
        b = sk.scalings_[:, i] / np.linalg.norm(sk.scalings_[:, i])
        assert abs(a @ b) == pytest.approx(1.0, abs=1e-9)  # the same direction (up to sign)
    np.testing.assert_allclose(ours["eigenvalues"] / ours["eigenvalues"].sum(), sk.explained_variance_ratio_,
                               rtol=1e-9)  # fmt: skip
    # the projections agree up to sign and offset, and both are in within-class standard deviations
    z = (x - ours["center"]) @ ours["scalings"].T
    zs = sk.transform(x)
    for i in range(2):
        assert abs(np.corrcoef(z[:, i], zs[:, i])[0, 1]) == pytest.approx(1.0, abs=1e-9)
    assert ours["scalings"][0] @ ours["sw"] @ ours["scalings"][0] == pytest.approx(1.0, rel=1e-9)


def test_lda_on_training_frames_matches_scikit_learn():
    cal, info = T.train(seed=3, n_per_class=6, keep_frames=True)
    x = np.stack([info["pm"], info["tm"]], axis=-1).reshape(-1, 2)
    y = np.repeat(info["label"], info["n_frames"])
    sk = sklearn_lda.LinearDiscriminantAnalysis(solver="eigen").fit(x, y)
    w = np.asarray(cal["lda"]["scalings"])
    b = sk.scalings_[:, 0]
    assert abs(w[0] @ b) / (np.linalg.norm(w[0]) * np.linalg.norm(b)) == pytest.approx(1.0, abs=1e-9)
    mz = np.asarray(cal["classes"]["lda"]["mean_z"])
    assert mz[0, 0] > mz[1, 0] > mz[2, 0] > mz[3, 0]  # healthy, valve, pressure, both along discriminant 1


def test_signs_are_fixed():
    x, y = _classes(np.random.default_rng(2))
    for flip in (1.0, -1.0):
        fit = T.fit_lda(flip * x, y)
        zm = (fit["means_x"] - fit["center"]) @ fit["scalings"].T
        assert zm[0, 0] > zm[1:, 0].mean()
        assert zm[2, 1] > zm[1, 1]


def test_referenced_projection_ignores_the_load():
    """Within runs the features move along a 'load' direction: the run-referenced discriminant is (nearly)
    orthogonal to it, the plain LDA is not."""
    rng = np.random.default_rng(4)
    n_runs, n_f = 200, 60
    dl = np.array([2.88, 0.48])
    shift = np.array([[0, 0], [0, -0.219], [1.797, 0], [1.797, -0.219]])
    lab = np.repeat(np.arange(4), n_runs // 4)
    loaded = np.tile(np.arange(n_runs // 4) % 2 == 1, 4)
    # per-run offsets (removed by a run's own reference): volumetric efficiency (theta) and a warm-up state
    # along a line steeper than the load's; they tilt the plain LDA away from the load-orthogonal direction
    base = (np.array([22.46, 4.935]) + rng.uniform(-1, 1, (n_runs, 1)) * np.array([0, 0.1])
            + rng.uniform(-1, 1, (n_runs, 1)) * np.array([1.0, 0.3]))  # fmt: skip
    noise = rng.normal(0, 0.01, (n_runs, n_f, 2))
    x = base[:, None, :] + shift[lab][:, None, :] + loaded[:, None, None] * dl + noise
    lda = T.fit_lda(x.reshape(-1, 2), np.repeat(lab, n_f))
    ref = T.fit_referenced(x, lab, loaded, lda, load_weight=1.0)
    cos = lambda v: abs(v @ dl) / np.linalg.norm(v) / np.linalg.norm(dl)  # noqa: E731
    assert cos(ref["scalings"][0]) < 0.01
    assert cos(lda["scalings"][0]) > 3 * cos(ref["scalings"][0])
    est = ref["load_shift_x"]  # loaded minus unloaded class means: the load plus the runs' offsets' noise
    assert np.linalg.norm(est - dl) < 0.1 * np.linalg.norm(dl)
    assert ref["scalings"][0] @ lda["sw"] @ ref["scalings"][0] == pytest.approx(1.0)  # the paper's units


def test_train_is_deterministic_and_seeded():
    a, _ = T.train(seed=5, n_per_class=4)
    b, _ = T.train(seed=5, n_per_class=4)
    c, _ = T.train(seed=6, n_per_class=4)
    assert a["checksum"] == b["checksum"] == lda_cal.checksum(a)
    assert c["checksum"] != a["checksum"]
    assert a["training"]["seed"] == 5 and a["training"]["n_runs"] == 16
    lda_cal.validate(a)


@pytest.mark.slow
def test_shipped_calibration_is_reproducible():
    """Retrain with the shipped file's recorded seed and size (the full 3200-run set, ~10-15 s): the same bits."""
    shipped = lda_cal.load()
    tr = shipped["training"]
    cal, _ = T.train(seed=tr["seed"], n_per_class=tr["n_per_class"])
    assert cal["checksum"] == shipped["checksum"]
    assert cal == shipped
