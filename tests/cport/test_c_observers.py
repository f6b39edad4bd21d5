"""The C manifold model, UIO and SMO against firmware_py/core/{manifold,uio,smo}.py in float32, for both manifold
models: hypothesis-generated sequences of (pressure, speed, command) deviations over and beyond the accepted input
box, with resyncs and a learned flow factor, through both; every returned value and state word identical bit for
bit. The manifold model's rate and one-frame advance are float32 in both (no float64 intermediate: the
reference's compiled return type is float32, the C functions return a float)."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from idlemon.firmware.core import manifold, smo, uio

from .cbind import ptr

P = st.floats(-20, 85, width=32)
N = st.floats(-600, 1300, width=32)
U = st.floats(-6, 12, width=32)
G = st.floats(-0.5, 0.5, width=32)
OPS = st.lists(st.tuples(st.sampled_from(["step"] * 9 + ["resync"]), P, N, U), min_size=1, max_size=50)
MODELS = ["linear", "nonlinear"]


def ret_type(fn, *args):
    """The return type numba compiled fn to for these arguments (a float32 result is boxed as a Python float)."""
    return fn.overloads[tuple(nb.typeof(a) for a in args)].signature.return_type


def f32bits(x) -> int:
    return int(np.float32(x).view(np.uint32))


@pytest.mark.parametrize("model", MODELS)
def test_layout_sizes(clib, model):
    assert uio.make_cal(np.float32, model).size == uio.NC and smo.make_cal(np.float32, model).size == smo.NC
    assert uio.STATE.size_bytes() == 4 * uio.NS and smo.STATE.size_bytes() == 4 * smo.NS


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=150, deadline=None)
@given(p=P, n=N, u=U, g=G)
def test_manifold_matches(clib, model, p, n, u, g):
    cal = uio.make_cal(np.float32, model)
    mf = cal[uio.C_MF:]
    p, n, u, g = np.float32(p), np.float32(n), np.float32(u), np.float32(g)
    assert f32bits(clib.mf_valve_flow(ptr(mf), u)) == f32bits(manifold.valve_flow_at(mf, 0, u))
    rate = manifold.rate_at(mf, 0, p, n, u, g)
    assert ret_type(manifold.rate_at, mf, 0, p, n, u, g) == nb.float32  # no float64 promotion in the float32 core
    assert f32bits(clib.mf_rate(ptr(mf), p, n, u, g)) == f32bits(rate)
    k, y, ts = cal[uio.C_K1], np.float32(p + 0.5), cal[uio.C_TS]
    adv = manifold.advance_at(mf, 0, p, n, u, g, k, y, ts)
    assert ret_type(manifold.advance_at, mf, 0, p, n, u, g, k, y, ts) == nb.float32
    assert f32bits(clib.mf_advance(ptr(mf), p, n, u, g, k, y, ts)) == f32bits(adv)


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=120, deadline=None)
@given(p0=P, n0=N, g=G, ops=OPS)
def test_uio_sequences_match(clib, model, p0, n0, g, ops):
    cal = uio.make_cal(np.float32, model)
    py = np.zeros(uio.NS, dtype=np.float32)
    c = np.zeros(uio.NS, dtype=np.float32)
    uio.init(py, cal, np.float32(p0), np.float32(n0))
    clib.uio_init(ptr(c), ptr(cal), p0, n0)
    py[uio.S_G] = c[uio.S_G] = g
    for op, p, n, u in ops:
        p, n, u = np.float32(p), np.float32(n), np.float32(u)
        if op == "step":
            want, got = uio.step(py, cal, p, n, u), clib.uio_step(ptr(c), ptr(cal), p, n, u)
        else:
            want, got = uio.resync(py, cal, p, n, u), clib.uio_resync(ptr(c), ptr(cal), p, n, u)
        assert f32bits(got) == f32bits(want), (op, p, n, u)
        assert (c.view(np.uint32) == py.view(np.uint32)).all(), (op, c, py)


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=120, deadline=None)
@given(p0=P, n0=N, g=G, ops=OPS, ws=st.lists(st.floats(-300, 300, width=32), min_size=50, max_size=50))
def test_smo_sequences_match(clib, model, p0, n0, g, ops, ws):
    cal = smo.make_cal(np.float32, model)
    py = np.zeros(smo.NS, dtype=np.float32)
    c = np.zeros(smo.NS, dtype=np.float32)
    smo.init(py, cal, np.float32(p0), np.float32(n0))
    clib.smo_init(ptr(c), ptr(cal), p0, n0)
    py[smo.S_G] = c[smo.S_G] = g
    for (op, _p, n, u), w in zip(ops, ws, strict=False):
        n, u, w = np.float32(n), np.float32(u), np.float32(w)
        if op == "step":
            want, got = smo.step(py, cal, n, u, w), clib.smo_step(ptr(c), ptr(cal), n, u, w)
        else:
            want, got = smo.resync(py, cal, n, u), clib.smo_resync(ptr(c), ptr(cal), n, u)
        assert f32bits(got) == f32bits(want), (op, n, u, w)
        assert (c.view(np.uint32) == py.view(np.uint32)).all(), (op, c, py)
