"""The OBD handler allocates nothing per request: a jitted loop of n requests of every kind (J1979 and OBD on UDS,
positive, negative, silent, the clears among them) over a memory the DTC kernels keep changing costs numba's NRT
the same number of allocations whatever n is; called from Python, the kernel costs exactly its argument wrapping
(numba wraps each array argument, without copying it, and frees the wrapper on return), whatever the request."""

import numba
import numpy as np
from idlemon.firmware.core import dtc, live, obd_service, uds_service
from idlemon.firmware.core.calibration import TABLE

from ..nrt import counting, stats

REQUESTS = (
    "01 00", "01 01 41", "01 0C 0B 05 0D 4C 1C", "01 02", "01 0C 0C 0C 0C 0C 0C 0C", "02 02 00", "02 0B 00 0C 00 05 01",
    "03", "07", "0A", "04", "06 00 20 E0", "06 E1", "06 E5", "09 00", "09 02", "09 06", "09 0A", "09 20",
    "22 FD 00 FD 01 FD 02 FD 03 FD 04", "22 F4 0C F4 01 F6 E1 F8 02 F8 0A F6 00", "22 12 34", "22 FD",
    "19 42 33 08 FF", "19 55 33", "19 02 FF", "19 01 08", "19 0A", "19 03", "19 04 05 07 00 00", "19 06 05 07 00 FF",
    "19 04 12 34 00 00", "19 14", "14 FF FF 33", "10 01", "10 03", "3E 00", "3E 80", "27 01", "41 00", "7F 01 12",
)  # fmt: skip


@numba.njit(cache=True)
def _drive(reqs, lens, d, g, m, c, mon, lf, li, ci, cb, out, events, n):
    total = 0
    for k in range(n):
        if k % 97 == 0:
            dtc._cycle_start_k(d, g)
        dtc._report_k(d, g, c, k % 4, (k // 5) % 3 == 0, 10 * k, 22.0, 800.0, 0.0, 4.9, 80.0, 0.1, 1.8)
        if k % 97 == 96:
            dtc._cycle_end_k(d, g, c, True, events)
        j = k % reqs.shape[0]
        total += uds_service.handle_k(reqs[j], lens[j], k % 2 == 1, d, g, m, c, mon, lf, li, ci, cb, out)
    return total


def _setup(dtype):
    cal = dtc.make_cal(TABLE)
    st = dtc.init(cal)
    reqs = np.zeros((len(REQUESTS), 64), dtype=np.uint8)
    lens = np.zeros(len(REQUESTS), dtype=np.int64)
    for j, h in enumerate(REQUESTS):
        b = bytes.fromhex(h)
        reqs[j, : len(b)] = np.frombuffer(b, dtype=np.uint8)
        lens[j] = len(b)
    lf, li = live.make(dtype)
    obd_service.fill_live(obd_service.Live(22.5, 800.0, 0.0, 80.0, 5.0, True, 9, 1, 2, 3, tuple(range(10)), (5, 6)),
                          lf, li)  # fmt: skip
    ci, cb = obd_service.cal_arrays(obd_service.make_cal(TABLE), uds_service.make_cal(TABLE))
    out = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
    events = np.zeros(dtc.N_DTC, dtype=np.int64)
    return st, (reqs, lens, st.d, st.g, st.m, cal.c, cal.mon, lf, li, ci, cb, out, events)


def _nrt_allocs(fn):
    """NRT allocations during fn()."""
    with counting():
        before = stats()
        fn()
        return stats().alloc - before.alloc


def test_a_loop_of_requests_does_not_allocate():
    for dtype in (np.float64, np.float32):
        st, args = _setup(dtype)
        assert _drive(*args, 50) > 0  # compile; answers were written
        # NRT's statistics are process-wide: another thread's numba call (a server a test left running) adds to a
        # measurement, never takes from it, so each count is the least of three
        counts = [min(_nrt_allocs(lambda n=n, a=args: _drive(*a, n)) for _ in range(3)) for n in (100, 100_000)]
        # the call itself costs one wrapper per array argument (the same for any n); the loop body none
        assert counts[1] == counts[0] <= len(args), (dtype, counts)
        assert st.g[dtc.G_CLEARS] > 0  # the clears (04, 14) ran among the requests


def test_a_call_from_python_costs_only_its_argument_wrapping():
    st, (reqs, lens, *rest) = _setup(np.float64)
    args = rest[:-1]  # the kernel's arrays after the request (no events)
    req = np.zeros(obd_service.MAX_ANSWER, dtype=np.uint8)
    n_arrays = 1 + sum(isinstance(a, np.ndarray) for a in args)
    per_request = []
    answered = 0
    for j in range(len(REQUESTS)):
        n = int(lens[j])
        req[:n] = reqs[j, :n]
        uds_service.handle_k(req, n, False, *args)  # compiled already or now
        k = []
        per_request.append(_nrt_allocs(lambda k=k, n=n: k.append(uds_service.handle_k(req, n, False, *args))))
        answered += k[0] > 0
    assert set(per_request) == {n_arrays}, dict(zip(REQUESTS, per_request, strict=True))
    assert answered >= 30  # most of the mix gets an answer on the physical ID
