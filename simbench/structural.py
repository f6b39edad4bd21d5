"""Structural analysis of the idle model e1..e11 (Yang & Rizzoni, section 2.3), Fault Diagnosis Toolbox.

The model is written in the toolbox's own format (a ``Symbolic`` model definition: unknowns ``x``, faults
``f``, known signals ``z``, parameters and relations, a ``DiffConstraint`` for every state) in two readings of
the lumped load T_fri+dist (``T_fd`` here):

- ``fault``: T_fd is a fault-like signal, to be detected and isolated (how section 2.3 and its Figures 4 and 5
  treat it). 12 unknowns, 14 equations, redundancy 2, four MSO sets.
- ``unknown``: T_fd is an unknown input (how the paper's variable list defines it, and what its UIO does: it
  estimates T_fd, i.e. decouples it). 13 unknowns, redundancy 1, one MSO set.

The public functions return plain dicts and lists of names, for the CLI to print or dump as JSON. Two toolbox
conventions are handled here, once: ``IsolabilityAnalysis`` returns a matrix in which 1 means NOT isolable
(its docstring says the opposite), and ``PlotDM(eqclass=True)`` crashes when the over-determined part has no
variables outside its equivalence classes.

The monitor's residuals (r_p and r_N of the UIO + SMO scheme, the two LDA stages) are described by the
equations each one uses; their fault signature matrix is derived from that with the same structural machinery
and compared with the MSO sets and with what the paper says of them.

The toolbox is an optional extra (``pip install idlemon[structural]``); importing this module needs it.
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import faultdiagnosistoolbox as fdt
import numpy as np
import sympy as sym
from faultdiagnosistoolbox import dmperm
from idlemon.simbench import params as P
from idlemon.simbench import plant

READINGS = ("fault", "unknown")
KNOWN = ["theta_cmd", "y1", "y2"]
FAULTS = ["f_thr", "f_p"]
LOAD = "T_fd"  # T_fri+dist: disturbance torque plus the friction torque above nominal
# Unknowns of e1..e11, then the derivatives that the differential constraints d1..d3 tie to their states.
UNKNOWNS = ["theta_act", "mdot_thr", "mdot_port", "m", "Pm", "Tm", "T_ind", "T_int", "N", "dm", "dTm", "dN"]
PARAMETERS = ["P0", "T0", "R", "k", "Vd", "Vm", "AF", "theta_spk", "J"] + [f"a{i}" for i in range(1, 15)]
EQUATIONS = [f"e{i}" for i in range(1, 12)] + ["d1", "d2", "d3"]

# The equations as the paper prints them; d1..d3 are the differential constraints, and c1 is the closed-loop
# assumption the data-driven scheme rests on (used only for the monitor's signature matrix).
EQUATION_TEXT = {
    "e1": "theta_act = theta_cmd + f_thr",
    "e2": "dm = mdot_thr - mdot_port",
    "e3": "mdot_thr = P0 sqrt(k/(R T0)) sqrt((2/(k+1))^((k+1)/(k-1)) (a1 theta_act^2 + a2 theta_act + a3))",
    "e4": "mdot_port = Vd N / (120 R Tm) (a4 Pm - a5)",
    "e5": "dTm = (mdot_thr (k T0 - Tm) - mdot_port (k-1) Tm) / m",
    "e6": "Pm = m R Tm / Vm",
    "e7": "T_ind = T_int (a9 AF^2 + a10 AF + a11) (a12 theta_spk^2 + a13 theta_spk + a14)",
    "e8": "T_int = a6 Pm + a7",
    "e9": "dN = (T_ind - T_fd) 30/(J pi)",
    "e10": "y1 = Pm + f_p",
    "e11": "y2 = N",
    "d1": "dm = d/dt m",
    "d2": "dTm = d/dt Tm",
    "d3": "dN = d/dt N",
    "c1": "N = N_ref (the speed controller holds the set point, seen in frame means over 0.5 s)",
}
# c1 measures N as e11 does (the set point instead of y2): it takes e11's place when a residual's
# over-determined part is matched against the MSO sets of the open-loop model.
STANDS_FOR = {"c1": "e11"}

# Every residual of the monitor decouples the load: the UIO estimates T_fd, the LDA is trained with and
# without load in every class. Decoupled signals are unknowns, which is the "unknown" reading's model.
DECOUPLED = [LOAD]
_LDA_EQUATIONS = ["e1", "e2", "e3", "e4", "e5", "e6", "d1", "d2", "e10", "c1"]
# What each residual computes, in structural terms: the model equations it uses, and what the paper says it is
# for (None: a decision between two faults, not a detector of one).
MONITOR_RESIDUALS = [
    {
        "name": "r_p",
        "scheme": "UIO+SMO",
        "equations": EQUATIONS,
        "paper_faults": ["f_p"],
        "how": "y1 - Pm_hat; Pm_hat from the SMO's manifold model (theta_cmd, e1-e6) and its speed model "
        "(e7-e9) driven by the UIO's T_fd_hat (from y1, y2 and y2'), held to y2 (e11)",
    },
    {
        "name": "r_N",
        "scheme": "UIO+SMO",
        "equations": EQUATIONS,
        "paper_faults": ["f_thr"],
        "how": "y2 - N_hat; the same observer chain as r_p",
    },
    {
        "name": "lda_healthy_vs_faulty",
        "scheme": "LDA",
        "equations": _LDA_EQUATIONS,
        "paper_faults": ["f_thr", "f_p"],
        "how": "discriminant 1 of the frame means of (y1, theta_cmd); no speed signal: the closed loop (c1) "
        "stands in for it",
    },
    {
        "name": "lda_valve_vs_pressure",
        "scheme": "LDA",
        "equations": _LDA_EQUATIONS,
        "paper_faults": None,
        "how": "the same discriminant; a second CUSUM decides valve or pressure once stage 1 has fired",
    },
]


def _relations(closed_loop: bool) -> list:
    theta_act, mdot_thr, mdot_port, m, Pm, Tm, T_ind, T_int, N, dm, dTm, dN = sym.symbols(UNKNOWNS)
    theta_cmd, y1, y2 = sym.symbols(KNOWN)
    f_thr, f_p = sym.symbols(FAULTS)
    T_fd, N_ref = sym.symbols([LOAD, "N_ref"])
    P0, T0, R, k, Vd, Vm, AF, theta_spk, J, *a = sym.symbols(PARAMETERS)
    a = [None] + a  # a[1]..a[14] as in the paper
    choked = (2 / (k + 1)) ** ((k + 1) / (k - 1))
    rels = [
        -theta_act + theta_cmd + f_thr,  # e1
        -dm + mdot_thr - mdot_port,  # e2
        # e3, as printed: the effective-area polynomial under the square root
        -mdot_thr
        + P0 * sym.sqrt(k / (R * T0)) * sym.sqrt(choked * (a[1] * theta_act**2 + a[2] * theta_act + a[3])),
        -mdot_port + Vd * N / (120 * R * Tm) * (a[4] * Pm - a[5]),  # e4
        -dTm + (mdot_thr * (k * T0 - Tm) - mdot_port * (k - 1) * Tm) / m,  # e5
        -Pm + m * R * Tm / Vm,  # e6
        # e7
        -T_ind
        + T_int * (a[9] * AF**2 + a[10] * AF + a[11]) * (a[12] * theta_spk**2 + a[13] * theta_spk + a[14]),
        -T_int + a[6] * Pm + a[7],  # e8
        -dN + (T_ind - T_fd) * 30 / (J * sym.pi),  # e9
        -y1 + Pm + f_p,  # e10
        -y2 + N,  # e11
        fdt.DiffConstraint("dm", "m"),  # d1
        fdt.DiffConstraint("dTm", "Tm"),  # d2
        fdt.DiffConstraint("dN", "N"),  # d3
    ]
    if closed_loop:
        rels.append(-N_ref + N)  # c1
    return rels


def model_definition(reading: str, *, closed_loop: bool = False) -> dict:
    """The toolbox's model definition of e1..e11 and d1..d3 under one reading of T_fd.

    closed_loop adds c1 (N = N_ref, N_ref known), the assumption of the data-driven scheme.
    """
    if reading not in READINGS:
        raise ValueError(f"reading: {reading!r} is not one of {READINGS}")
    fault = reading == "fault"
    return {
        "type": "Symbolic",
        "x": UNKNOWNS + ([] if fault else [LOAD]),
        "f": FAULTS + ([LOAD] if fault else []),
        "z": KNOWN + (["N_ref"] if closed_loop else []),
        "parameters": PARAMETERS,
        "rels": _relations(closed_loop),
    }


def build_model(reading: str, *, closed_loop: bool = False) -> fdt.DiagnosisModel:
    """A DiagnosisModel with the paper's equation names (e1..e11, d1..d3 [, c1]), not e1..e14."""
    title = {"fault": "T_fri+dist as a fault", "unknown": "T_fri+dist as an unknown input"}
    model = fdt.DiagnosisModel(
        model_definition(reading, closed_loop=closed_loop), name=f"Idle model, {title[reading]}"
    )
    model.e = EQUATIONS + (["c1"] if closed_loop else [])
    return model


def _names(names: list[str], idx) -> list[str]:
    return [names[i] for i in sorted(int(i) for i in idx)]


def _columns(names: list[str], matrix: np.ndarray, rows) -> list[str]:
    """The names of the columns with an entry in any of rows (faults of F, known signals of Z)."""
    rows = list(rows)
    return [names[j] for j in np.flatnonzero(np.any(matrix[rows, :], axis=0))] if rows else []


def pairs_text(pairs: list[list[str]]) -> str:
    return ", ".join("/".join(p) for p in pairs) or "none"


def redundancy(model) -> dict:
    """Sizes and the degree of redundancy (equations minus unknowns of the over-determined part)."""
    return {
        "unknowns": model.nx(),
        "known": model.nz(),
        "faults": model.nf(),
        "equations": model.ne(),
        "redundancy": int(model.Redundancy()),
        "whole_model_overdetermined": bool(model.IsPSO()),
    }


def dm_decomposition(model) -> dict:
    """Dulmage-Mendelsohn decomposition and the equivalence classes of its over-determined part M+.

    Classes are in the toolbox's order: the classes of several equations (with their derivative constraints),
    then the single equations. "free_variables": the variables of M+ outside every class (when there are none,
    the toolbox's PlotDM(eqclass=True) crashes).
    """
    dm = model.GetDMParts()
    out = {
        "under": {"equations": _names(model.e, dm.Mm.row), "variables": _names(model.x, dm.Mm.col)},
        "just": [{"equations": _names(model.e, b.row), "variables": _names(model.x, b.col)} for b in dm.M0],
        "over": {"equations": _names(model.e, dm.Mp.row), "variables": _names(model.x, dm.Mp.col)},
        "equivalence_classes": [],
        "free_variables": [],
    }
    if len(dm.Mp.row):
        pso = dmperm.PSODecomposition(model.X[dm.Mp.row, :][:, dm.Mp.col])
        classes = [ec.row for ec in pso["eqclass"]] + [[r] for r in pso["trivclass"]]
        out["equivalence_classes"] = [_names(model.e, dm.Mp.row[np.asarray(c, dtype=int)]) for c in classes]
        out["free_variables"] = _names(model.x, dm.Mp.col[np.asarray(pso["X0"], dtype=int)])
    return out


def detectability(model, causality: str = "mixed") -> dict:
    df, ndf = model.DetectabilityAnalysis(causality=causality)
    return {"detectable": list(df), "not_detectable": list(ndf)}


def _pairs(faults: list[str], im: np.ndarray) -> dict:
    """Pairs from an isolability matrix in the toolbox's convention: im[i, j] == 0 <=> i isolable from j."""
    can = im == 0
    out = {"isolable": [], "not_isolable": [], "one_way": []}
    for i, j in combinations(range(len(faults)), 2):
        if can[i, j] and can[j, i]:
            out["isolable"].append([faults[i], faults[j]])
        else:
            out["not_isolable"].append([faults[i], faults[j]])
            if can[i, j] or can[j, i]:
                a, b = (i, j) if can[i, j] else (j, i)
                out["one_way"].append([faults[a], faults[b]])  # a can be told from b, not b from a
    return out


def isolability(model, causality: str = "mixed") -> dict:
    """Single-fault isolability.

    "matrix" is the toolbox's: 1 means NOT isolable, a 0 in row i, column j means fault i can be told from
    fault j. "isolable" lists the pairs isolable both ways, "one_way" [a, b] where only a can be told from b.
    """
    im = model.IsolabilityAnalysis(causality=causality)
    return {
        "faults": list(model.f),
        "matrix": im.tolist(),
        "convention": "1 = not isolable",
        **_pairs(model.f, im),
    }


def mso_sets(model) -> list[dict]:
    """The MSO sets in the toolbox's order, with the faults each responds to and the known signals it uses."""
    out = []
    for n, mso in enumerate(model.MSO(), start=1):
        rows = sorted(int(i) for i in mso)
        out.append(
            {
                "name": f"MSO{n}",
                "equations": [model.e[i] for i in rows],
                "faults": _columns(model.f, model.F, rows),
                "known": _columns(model.z, model.Z, rows),
            }
        )
    return out


def sensor_placement(model) -> list[list[str]]:
    """The minimal sets of extra (fault-free) sensors of unknowns that give full single-fault isolability.

    [[]]: none needed. From the toolbox's SensorPlacementIsolability.
    """
    sets, _ = model.SensorPlacementIsolability()
    return [sorted(str(v) for v in s) for s in sets]


def isolability_with_load(mso: list[dict], faults: list[str]) -> dict:
    """Isolability of the other faults by the MSO sets while the load is present too (a double fault).

    The paper's runs carry a load most of the time (warm-up friction over 60 s, accessory pulses); every test
    sensitive to T_fd then fires whatever the fault, so only the union of the two signatures is seen.
    """

    def signature(f):
        return tuple(bool({f, LOAD} & set(m["faults"])) for m in mso)

    out = {"isolable": [], "not_isolable": []}
    for a, b in combinations([f for f in faults if f != LOAD], 2):
        out["isolable" if signature(a) != signature(b) else "not_isolable"].append([a, b])
    return out


def monitor_fsm(model, mso: list[dict], structural: dict) -> dict:
    """The fault signature matrix of the residuals the monitor uses, derived from their equations.

    A residual responds to the faults of the over-determined part of its equation set once the signals it
    decouples (DECOUPLED) are unknowns. Columns are the reading's faults (a decoupled one's column is 0).
    Compared with the reading's MSO sets (which one each residual realises), with the paper's intended
    signatures, and with the structural isolability of the model (`structural`, from isolability()).
    `model` is the reading's model (build_model), `mso` its mso_sets().
    """
    faults = list(model.f)
    # with the decoupled signals as unknowns: the "unknown" model, with c1 for the LDA
    decoupled = {cl: build_model("unknown", closed_loop=cl) for cl in (False, True)}
    residuals, matrix = [], []
    for res in MONITOR_RESIDUALS:
        m = decoupled["c1" in res["equations"]]
        rows = [m.e.index(e) for e in res["equations"]]
        dm = dmperm.GetDMParts(m.X[rows, :])
        over = [rows[i] for i in dm.Mp.row]
        over_names = _names(m.e, over)
        sensitive = _columns(m.f, m.F, over)
        as_open_loop = sorted(STANDS_FOR.get(e, e) for e in over_names)
        paper = res["paper_faults"]
        residuals.append(
            {
                "name": res["name"],
                "scheme": res["scheme"],
                "how": res["how"],
                "equations": list(res["equations"]),
                "decoupled": list(DECOUPLED),
                "known": _columns(m.z, m.Z, rows),
                "overdetermined_equations": over_names,
                "redundancy": len(dm.Mp.row) - len(dm.Mp.col),
                "faults": sensitive,
                "realises_mso": [s["name"] for s in mso if sorted(s["equations"]) == as_open_loop],
                "paper_faults": paper,
                "agrees_with_paper": None if paper is None else sorted(paper) == sorted(sensitive),
            }
        )
        matrix.append([int(f in sensitive) for f in faults])
    im = model.IsolabilityAnalysisFSM(np.array(matrix))
    pairs = _pairs(faults, im)
    return {
        "faults": faults,
        "residuals": residuals,
        "matrix": matrix,
        "isolability_matrix": im.tolist(),
        **pairs,
        "structurally_isolable": structural["isolable"],
        "lost": [p for p in structural["isolable"] if p not in pairs["isolable"]],
    }


def steady_state_shifts() -> dict:
    """How far each fault moves the manifold relation theta_cmd <-> y1 at a given speed: linear model, dm = 0.

    From section 3.1, Pm = C11 m and 0 = a11 m + a12 N + b11 theta + b12: a valve bias moves the true Pm by
    C11 b11 f_thr / (-a11) at the same theta_cmd and N, closed loop or not; a sensor bias moves y1 by f_p.
    Both in the same direction. The manifold's time constant is 1/(-a11).
    """
    lin = plant.PAPER_LINEAR  # x = (m [kg], N [rpm]), theta in % opening, Pm in Pa
    a11, b11, c11 = lin["A"][0, 0], lin["B"][0, 0], lin["C"][0, 0]
    thr = c11 * b11 * P.F_VALVE / (-a11)
    f_p = P.F_PRESS * 1e3
    return {
        "f_thr_pct": P.F_VALVE,
        "f_thr_Pa": thr,
        "f_p_Pa": f_p,
        "both_Pa": thr + f_p,
        "tau_manifold_s": 1.0 / (-a11),
    }


def explain(reading: str, result: dict) -> list[str]:
    """What a reading means for the residual generators, in sentences built from the computed result."""
    fsm, mso = result["fsm"], result["mso"]
    res = {x["name"]: x for x in fsm["residuals"]}
    msos = "; ".join(f"{s['name']} ({', '.join(s['faults'])})" for s in mso)
    iso = pairs_text(result["isolability"]["isolable"])
    lines = []
    if reading == "fault":
        class_of = {
            f: next((n for n, c in enumerate(result["equivalence_classes"]) if set(eqs) <= set(c)), None)
            for f, eqs in result["model"]["fault_equations"].items()
        }
        own = None not in class_of.values() and len(set(class_of.values())) == len(class_of)
        whole = "the whole model is" if result["whole_model_overdetermined"] else "not all of the model is"
        blind = ", ".join(s["name"] for s in mso if LOAD not in s["faults"]) or "none"
        loaded = pairs_text(result["isolability_with_load"]["not_isolable"])
        detectable = ", ".join(result["detectable"]) or "none"
        lines += [
            f"T_fri+dist as a fault (the paper's reading): redundancy {result['redundancy']}, {whole} "
            f"over-determined, each fault {'is' if own else 'is NOT'} in an equivalence class of its own; "
            f"detectable: {detectable}; isolable: {iso} (the paper's Figure 5).",
            f"Isolation needs tests that respond to T_fd: {msos}. Blind to the load: {blind}.",
            "With a load present at the same time (warm-up friction, accessory pulses: much of every run) "
            f"every T_fd-sensitive test fires anyway; not isolable while loaded: {loaded}.",
            "A monitor that decouples T_fd (the UIO estimates it) keeps only the load-blind tests; its "
            f"residuals isolate: {pairs_text(fsm['isolable'])} (lost against the structure: "
            f"{pairs_text(fsm['lost'])}).",
        ]
    else:
        just = sorted((e for b in result["dm"]["just"] for e in b["equations"]), key=EQUATIONS.index)
        lines += [
            "T_fri+dist as an unknown input (the paper's variable list, and what its UIO does): redundancy "
            f"{result['redundancy']}; {', '.join(just)} only determine T_fd and the torques (the "
            f"just-determined part), so the speed dynamics carry no redundancy. MSO sets: {msos}.",
            f"Detectable: {', '.join(result['detectable']) or 'none'}; isolable: {iso}. Every residual "
            "robust to the load is a form of the one manifold test (theta_cmd, y1, y2 through e1-e6).",
            "Sets of extra (fault-free) sensors that would make every fault isolable: "
            + (" ".join("{" + ", ".join(x) + "}" for x in result["sensor_placement"]) or "none")
            + ".",
        ]
    rp, rn, lda = res["r_p"], res["r_N"], res["lda_healthy_vs_faulty"]
    shifts = steady_state_shifts()
    lines += [
        "r_p and r_N use the whole observer chain; with T_fd decoupled their over-determined part is "
        f"{', '.join(rp['realises_mso']) or 'no MSO'}: both respond to {', '.join(rp['faults'])} (the paper: "
        f"r_p to {', '.join(rp['paper_faults'])}, r_N to {', '.join(rn['paper_faults'])}). r_N sees f_p "
        "through the UIO's T_fd_hat, which uses y1.",
        "Both LDA stages project the same two signals (theta_cmd, y1) and realise "
        f"{', '.join(lda['realises_mso']) or 'no MSO'} with c1 for e11: the valve-vs-pressure stage cannot "
        "rest on structure.",
        "So f_thr and f_p are told apart by size and dynamics, not structure. Linear model, steady state: "
        f"f_thr ({shifts['f_thr_pct']} %) moves the manifold relation by {shifts['f_thr_Pa']:.0f} Pa of y1, "
        f"f_p by {shifts['f_p_Pa']:.0f} Pa, in the same direction (both: {shifts['both_Pa']:.0f} Pa); f_p "
        "steps within a sample, f_thr builds up with the manifold lag "
        f"(tau {shifts['tau_manifold_s']:.2f} s) and the speed controller's response.",
    ]
    return lines


def analyse(reading: str) -> dict:
    """Everything for one reading, as plain data."""
    model = build_model(reading)
    dm = dm_decomposition(model)
    mso = mso_sets(model)
    iso = isolability(model)
    result = {
        "reading": reading,
        "model": {
            "unknowns": list(model.x),
            "known": list(model.z),
            "faults": list(model.f),
            "fault_equations": {
                f: _names(model.e, np.flatnonzero(model.F[:, j])) for j, f in enumerate(model.f)
            },
            "equations": {e: EQUATION_TEXT[e] for e in model.e},
        },
        **redundancy(model),
        "dm": {k: dm[k] for k in ("under", "just", "over", "free_variables")},
        "equivalence_classes": dm["equivalence_classes"],
        **detectability(model),
        "isolability": iso,
        "causality": {
            c: {
                "detectable": detectability(model, c)["detectable"],
                "isolable": isolability(model, c)["isolable"],
            }
            for c in ("int", "der")
        },
        "mso": mso,
        "sensor_placement": sensor_placement(model),
        "fsm": monitor_fsm(model, mso, iso),
    }
    if reading == "fault":
        result["isolability_with_load"] = isolability_with_load(mso, model.f)
    result["explanation"] = explain(reading, result)
    return result


def analyse_all() -> dict:
    return {reading: analyse(reading) for reading in READINGS}


def write_plots(directory: Path) -> list[Path]:
    """PNGs like the paper's Figures 4 (incidence matrix) and 5 (DM decomposition, isolability matrix)."""
    from matplotlib.figure import Figure  # no pyplot state: Agg whatever the default backend

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for reading in READINGS:
        model = build_model(reading)
        fig = Figure(figsize=(10, 6), layout="constrained")
        ax = fig.subplots()
        model.PlotModel(ax=ax, verbose=True)
        ax.set_title(f"Structural incidence matrix: {model.name}")
        written.append(directory / f"incidence_{reading}.png")
        fig.savefig(written[-1], dpi=120)

        fig = Figure(figsize=(14, 6), layout="constrained")
        ax_dm, ax_im = fig.subplots(1, 2, width_ratios=[2, 1])
        # PlotDM(eqclass=True) indexes with an empty float array when M+ has no free variables
        eqclass = bool(dm_decomposition(model)["free_variables"])
        model.PlotDM(ax=ax_dm, eqclass=eqclass, fault=True, verbose=True)
        ax_dm.set_title(
            "Dulmage-Mendelsohn decomposition" + (", equivalence classes shaded" if eqclass else "")
        )
        model.IsolabilityAnalysis(ax=ax_im)
        ax_im.set_title("Isolability matrix")
        ax_im.set_xlabel("a dot: row fault NOT isolable from column fault")
        written.append(directory / f"dm_isolability_{reading}.png")
        fig.savefig(written[-1], dpi=120)
    return written
