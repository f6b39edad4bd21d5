"""The float32 core computes in float32 only: the LLVM IR of the per-frame kernels compiled for float32 arrays (the
model-based step with its input check, UIO, SMO, manifold model and CUSUMs inlined or called, the data-driven step,
the fault estimator's step) holds no double-precision value: no `double` operand, no fpext. A float64 literal or an
int64 x float32 compare (numba promotes both to float64) would put software doubles on a single-precision FPU such
as the Cortex-M4F's.

Numba shows no IR for kernels loaded from its cache, so the check compiles them in a subprocess with an empty
cache directory."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from idlemon.firmware.core import manifold

SCRIPT = textwrap.dedent("""
    import json, re, sys
    import numpy as np
    from idlemon.firmware.core import input_check as IC
    from idlemon.firmware.core import fault_estimator, lda_detector, model_fdi
    from idlemon.firmware.host import lda_cal

    f = np.float32
    found = {}

    def doubles(fn):
        out = []
        for sig, ir in fn.inspect_llvm().items():
            if "float64" in str(sig):
                continue
            native = False
            for line in ir.splitlines():
                if line.startswith(("define", "declare")):
                    # the compiled function and its callees; not the Python-object wrapper (unboxing the
                    # arguments: PyFloat_AsDouble) nor declarations of the runtime's functions
                    native = line.startswith("define") and "cpython" not in line and "cfunc" not in line
                elif native and (re.search(r"\\bdouble\\b", line) or "fpext" in line):
                    out.append(line.strip())
        return out

    for model in ("nonlinear", "linear"):
        st, ist = model_fdi.make_state(f)
        cal = model_fdi.make_cal(f, manifold_model=model)
        cal_i = model_fdi.make_cal_i()
        model_fdi.step(st, ist, cal, cal_i, f(40.0), f(800.0), f(20.0), 0)
    found["model_fdi.step"] = doubles(model_fdi.step)
    sf, si = lda_detector.new_state(f)
    lda_detector.step(sf, si, lda_cal.load_array(dtype=f), lda_detector.make_cal_i(), IC.make_state(), IC.make_cal(f),
                      f(40.0), f(800.0), f(20.0), 0)
    found["lda_detector.step"] = doubles(lda_detector.step)
    st, ist = fault_estimator.make_state(f)
    fault_estimator.step(st, ist, fault_estimator.make_cal(f), fault_estimator.make_cal_i(), f(40.0), f(800.0), f(20.0),
                         0)
    found["fault_estimator.step"] = doubles(fault_estimator.step)
    found["_signatures"] = [str(s) for s in
                            model_fdi.step.signatures + lda_detector.step.signatures + fault_estimator.step.signatures]
    json.dump(found, sys.stdout)
""")


@pytest.fixture(scope="module")
def ir_report(tmp_path_factory):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path_factory.mktemp("numba_cache")))
    res = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=600,
                         check=False)  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout)


def test_kernels_compiled_for_float32(ir_report):
    sigs = ir_report["_signatures"]
    assert all("float32" in s for s in sigs) and len(sigs) == 3, sigs


@pytest.mark.parametrize("kernel", ["model_fdi.step", "lda_detector.step", "fault_estimator.step"])
def test_no_double_arithmetic(ir_report, kernel):
    assert ir_report[kernel] == [], "\n".join(ir_report[kernel][:20])


def test_fconst_keeps_the_float64_literal():
    """In the float64 core the typed constants are the literals they replace (the float64 core is unchanged)."""
    from idlemon.firmware.core.csem import fconst

    assert fconst(1.0 / 6.0, np.float64(2.0)) == 1.0 / 6.0
    assert type(fconst(1.0 / 6.0, np.float32(2.0))) is np.float32
    mf = np.zeros(manifold.NC, dtype=np.float64)
    manifold.fill(mf, 0, "nonlinear")
    p, n, u, g, k, y, ts = 3.0, -120.0, 1.5, 0.01, 20.0, 3.5, 0.005
    x = ts * (mf[manifold.C_CPORT] * (n + mf[manifold.C_N0]) + k)
    d = manifold.rate_at(mf, 0, p, n, u, g) + k * (y - p)
    assert manifold.advance_at(mf, 0, p, n, u, g, k, y, ts) == p + ts * (1.0 - x * (0.5 - x * (1.0 / 6.0))) * d
