"""`idlemon linearize`: the plant's finite-difference linearisation beside the paper's matrices."""

from __future__ import annotations

import json

import numpy as np


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser(
        "linearize", help="linearise the plant at the nominal point (paper section 3.1)"
    )
    p.add_argument("--json", action="store_true", help="print A, B, E, C and the nominal point as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from idlemon.simbench import plant

    lin = plant.linearize()
    if args.json:
        doc = {k: np.asarray(lin[k]).tolist() for k in "ABEC"}
        doc.update(lin["nominal"])
        print(json.dumps(doc, indent=2))
        return 0
    nom = lin["nominal"]
    print(f"nominal point: m = {nom['m'] * 1e3:.5f} g, N = {nom['N']:.1f} rpm, Pm = {nom['Pm'] / 1e3:.4f} kPa, "
          f"Tm = {nom['Tm']:.2f} K, theta = {nom['theta']:.4f} %")  # fmt: skip
    print(f"{'entry':6} {'idlemon':>14} {'paper':>14} {'rel. error':>11}")
    for k in "ABEC":
        ours, paper = np.asarray(lin[k]), plant.PAPER_LINEAR[k]
        for (i, j), p in np.ndenumerate(paper):
            o = ours[i, j]
            rel = "" if p == 0 else f"{(o - p) / p * 100:+.4f} %"
            print(f"{k}{i + 1}{j + 1:<4} {o:14.6g} {p:14.6g} {rel:>11}")
    return 0
