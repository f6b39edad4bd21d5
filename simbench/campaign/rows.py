"""Scenario rows of a campaign chunk, generated from its identity alone (campaign seed, kind, chunk index).

Disturbances are the paper's validation/test distribution (``scenarios.validation_test_set``: cold-start level,
kv0, one or two load pulses) drawn from a seed derived from the chunk's identity, so a chunk is the same rows on
any worker, in any order, on a retry. The faults are then set per kind:

- false alarm: no fault. Rows come in engines of ``n_cycles`` operation cycles; the cycles of one engine share
  its kv0 (each cycle has its own cold start, load pulses and noise).
- sweep: one fault (valve or pressure) of a given signed size (scenarios: a positive valve fault passes more
  air than commanded, a positive pressure fault reads high), its onset ~ U(2, 115) s as in the paper's set, no other
  fault. Every grid point uses the same disturbance rows for a given sub-chunk (common random numbers: the
  detection curve against size is not blurred by population noise between points).
"""

from __future__ import annotations

import numpy as np
from idlemon.simbench import params as P
from idlemon.simbench import scenarios as S

KIND_TAGS = {"false-alarm": 0xFA, "sweep": 0x5E}
FAULT_COLS = {"valve": (S.COL_T_VALVE, S.COL_F_VALVE), "pressure": (S.COL_T_PRESS, S.COL_F_PRESS)}
PAPER_SIZE = {"valve": P.F_VALVE, "pressure": P.F_PRESS}  # % opening, kPa


def chunk_seed(seed: int, kind: str, chunk: int) -> int:
    """A 63-bit seed for one chunk's rows."""
    ss = np.random.SeedSequence([int(seed), KIND_TAGS[kind], int(chunk)])
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def _population(seed: int, n: int) -> np.ndarray:
    n_even = n + (n % 2)
    tab = S.validation_test_set(seed=seed, n_runs=n_even).table[:n].copy()
    tab[:, S.COL_T_VALVE] = np.inf
    tab[:, S.COL_T_PRESS] = np.inf
    return tab


def false_alarm_rows(seed: int, chunk: int, n_runs: int, n_cycles: int) -> np.ndarray:
    """n_runs healthy rows (a multiple of n_cycles): engines of n_cycles cycles sharing kv0."""
    if n_runs % n_cycles:
        raise ValueError("n_runs must be a multiple of n_cycles")
    tab = _population(chunk_seed(seed, "false-alarm", chunk), n_runs)
    kv = tab[::n_cycles, S.COL_KV0]
    tab[:, S.COL_KV0] = np.repeat(kv, n_cycles)
    return tab


def sweep_rows(seed: int, sub_chunk: int, n_runs: int, fault: str, size: float) -> np.ndarray:
    """n_runs rows with only `fault` of `size` (its unit: % opening or kPa), onsets ~ U(2, 115) s."""
    cs = chunk_seed(seed, "sweep", sub_chunk)
    tab = _population(cs, n_runs)
    rng = np.random.default_rng(np.random.SeedSequence([cs, 1]))
    onset = rng.uniform(P.T_KEEP_S, P.DURATION_S - 5.0, n_runs)
    t_col, f_col = FAULT_COLS[fault]
    tab[:, t_col] = onset
    tab[:, f_col] = size
    return tab
