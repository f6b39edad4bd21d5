"""The fixed-point models (model-based and data-driven detectors, fault estimator) are integer-only: no float type
in any jitted function's typed IR, no float operation in its source (AST), and the doc's Q-format tables are the
declaration's."""

from __future__ import annotations

import ast
import inspect
import re
from pathlib import Path

import numba as nb
import numpy as np
import pytest
from idlemon.firmware.core.fixed import estimator_q as EQ
from idlemon.firmware.core.fixed import lda_q as LQ
from idlemon.firmware.core.fixed import model_fdi_q as MQ
from idlemon.firmware.core.fixed import qspec as QS
from numba.core import types

ROOT = Path(__file__).resolve().parents[2]
_JITTED = [getattr(m, n) for m in (MQ, LQ, EQ) for n in dir(m)
           if isinstance(getattr(m, n), nb.core.registry.CPUDispatcher)
           and getattr(m, n).py_func.__module__ == m.__name__]  # fmt: skip


def _run_once():
    r = np.array([2246, 3200, 4934], dtype=np.int64)
    qc = MQ.make_cal()
    qs, ist = MQ.make_state()
    dec = np.empty(300, np.int64)
    ticks = np.arange(300, dtype=np.int64)
    ticks[200:] += 3  # a gap: the resync path
    MQ.run_frames(qs, ist, qc, np.full(300, r[0]), np.full(300, r[1]), np.full(300, r[2]), ticks, dec)
    MQ.step(qs, ist, qc, r[0], r[1], r[2], 1000)


def _float_types(t) -> bool:
    if isinstance(t, types.Float | types.Complex):
        return True
    if isinstance(t, types.Array):
        return _float_types(t.dtype)
    if isinstance(t, types.BaseTuple):
        return any(_float_types(x) for x in t)
    return False


_A = types.Array(types.int64, 1, "C")
_I = types.int64
_SIGS = {(MQ, "step"): (_A, _A, _A, _I, _I, _I, _I), (MQ, "_start"): (_A, _A, _A, _I, _I, _I),
         (MQ, "_init_observers"): (_A, _A, _A, _I, _I), (MQ, "_keyon_check"): (_A, _A, _A, _I),
         (MQ, "learned"): (_A,) * 4, (MQ, "reset_learned"): (_A,) * 4,
         (LQ, "step"): (_A, _A, _A, _A, _I, _I, _I, _I), (LQ, "step_checked"): (_A, _A, _A, _I, _I, _I, _I, _I),
         (LQ, "_close_half"): (_A, _A, _A, _I), (LQ, "frame"): (_A, _A, _A, _I, _I, _I, _I),
         (LQ, "_init_reference"): (_A, _A, _A, _I, _I),
         (EQ, "step"): (_A, _A, _A, _I, _I, _I, _I), (EQ, "_start"): (_A, _A, _A, _I, _I, _I),
         (EQ, "_keyon_check"): (_A, _A, _A), (EQ, "learned"): (_A,) * 4, (EQ, "reset_learned"): (_A,) * 4}  # fmt: skip


@pytest.fixture(scope="module")
def fresh():
    """A fresh (uncached) compilation of each non-inlined function with the arguments the step gets (int64 arrays
    and scalars); the inlined helpers are part of their callers' IR."""
    out = {}
    for (mod, name), sig in _SIGS.items():
        d = nb.njit(getattr(mod, name).py_func)
        d.compile(sig)
        out[f"{mod.__name__.rsplit('.', 1)[1]}.{name}"] = (d, sig)
    return out


def test_no_float_type_in_the_typed_ir(fresh):
    for name, (d, sig) in fresh.items():
        cres = d.overloads[sig]
        assert not _float_types(cres.signature.return_type), name
        typemap = cres.type_annotation.typemap
        assert len(typemap) > 5, name
        bad = {v: t for v, t in typemap.items() if _float_types(t)}
        assert not bad, (name, bad)


_FLOAT_LLVM = re.compile(r"\b(fadd|fsub|fmul|fdiv|frem|fcmp|fptosi|fptoui|sitofp|uitofp|fpext|fptrunc|double|float)\b")


def test_no_float_instruction_in_the_llvm_ir(fresh):
    """Not one floating-point instruction or type in the LLVM IR of the step and its non-inlined callees."""
    for name, (d, sig) in fresh.items():
        ir = d.inspect_llvm(sig)
        assert "define" in ir, name  # the function's own code, not an empty module
        if name in ("model_fdi_q.step", "lda_q.frame", "estimator_q.step"):  # the inlined helpers' products, shifts
            assert re.search(r"\bmul\b", ir) and re.search(r"\bashr\b", ir)
        hits = sorted({m.group(0) for m in _FLOAT_LLVM.finditer(ir)})
        assert not hits, (name, hits)


def test_no_float_operation_in_the_jitted_source():
    for d in _JITTED:
        tree = ast.parse(inspect.getsource(d.py_func).lstrip())
        for node in ast.walk(tree):
            where = f"{d.py_func.__name__}: line {getattr(node, 'lineno', '?')}"
            assert not (isinstance(node, ast.Constant) and isinstance(node.value, float)), where
            assert not (isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div)), where  # true division
            if isinstance(node, ast.Attribute):
                assert not (isinstance(node.value, ast.Name) and node.value.id == "math"), where
                assert "float" not in node.attr, where
            if isinstance(node, ast.Name):
                assert node.id not in ("float", "math"), where


def test_every_state_entry_and_coefficient_fits_its_word():
    for e in QS.QSTATE.entries:
        assert -(2**31) <= e.lo <= e.hi <= 2**31 - 1, e
    for k, c in QS.COEFS.items():
        assert 1 <= c.shift <= 62, k
        assert abs(c.mantissa(c.cmax)) <= 2**30, k  # the bound itself fits: |x m| < 2**61 in int64
    for e in QS.QESTATE.entries:
        assert -(2**31) <= e.lo <= e.hi <= 2**31 - 1, e
    for k, c in QS.ECOEFS.items():
        assert 1 <= c.shift <= 62, k
        assert abs(c.mantissa(c.cmax)) <= 2**c.mbits, k


def test_porting_doc_prints_the_declaration():
    doc = (ROOT / "docs" / "porting.md").read_text()
    assert QS.markdown_formats() in doc
    assert QS.markdown_state() in doc
    assert QS.markdown_coefficients() in doc
    est = (ROOT / "docs" / "estimator.md").read_text()
    assert QS.markdown_estimator_state() in est
    assert QS.markdown_estimator_coefficients() in est
