"""`idlemon figures`: regenerate the README's pictures into DIR (default docs/img): the rerun viewer's picture of
the demo recording, Figure 3 (healthy vs faulty), Figure 10 (residual distributions) and Figure 11 (ROC curves)
of the model-based detector, drawn by the simulator's and the benchmark's own plotting functions."""

from __future__ import annotations

import argparse
import contextlib
import io
import shutil
import sys
import tempfile
import warnings
from pathlib import Path

FILES = ("demo_rerun.png", "fig03_signals.png", "fig10_residuals.png", "fig11_roc.png")


def add_subparser(subparsers) -> None:
    p = subparsers.add_parser("figures", help="regenerate the README's pictures (docs/img)", description=__doc__)
    p.add_argument("--out", default="docs/img", metavar="DIR", help="where to write them (default docs/img)")
    p.add_argument("--no-screenshot", action="store_true", help="leave out the rerun viewer's picture (needs Xvfb "
                   "and a Vulkan driver: Debian packages xvfb, mesa-vulkan-drivers)")  # fmt: skip
    p.add_argument("--width", type=int, default=1600, help="width in pixels of the viewer's picture (default 1600)")
    p.set_defaults(func=run)


def _shrink(png: Path, width: int) -> None:
    """Scale a (HiDPI) screenshot to `width` pixels and store it with a 256-colour palette (a few hundred kB)."""
    from PIL import Image

    with Image.open(png) as im:
        im = im.convert("RGB")
        if im.width > width:
            im = im.resize((width, round(im.height * width / im.width)), Image.Resampling.LANCZOS)
        im.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(png, optimize=True)


def _demo_screenshot(out: Path, width: int) -> Path:
    from idlemon.tools.commands import demo

    from idlemon.errors import ConfigError

    p = argparse.ArgumentParser()
    demo.add_subparser(p.add_subparsers())
    with tempfile.TemporaryDirectory() as tmp:
        png = out / FILES[0]
        args = p.parse_args(["demo", "--rerun", str(Path(tmp) / "demo.rrd"), "--screenshot", str(png),
                             "--window-size", f"{width}x{width * 5 // 8}"])  # fmt: skip
        with contextlib.redirect_stdout(io.StringIO()):
            rc = demo.run(args)
        if rc != 0:
            raise ConfigError("screenshot", "the demo or its screenshot failed (see above)")
    _shrink(png, width)
    return png


def _fig3(out: Path) -> Path:
    from idlemon.simbench import plant, plots
    from idlemon.simbench import scenarios as S

    runs = [(f"Figure 3, {n}", plant.simulate_batch(S.named(f"fig3-{n}").table)) for n in ("healthy", "faulty")]
    path = out / FILES[1]
    with warnings.catch_warnings():  # the healthy run has no fault line to put in a legend
        warnings.simplefilter("ignore", UserWarning)
        plots.plot_runs(runs, path)
    return path


def _bench_figures(out: Path) -> list[Path]:
    """The model-based evaluation of `idlemon bench fdi --plots` (its default 1000 + 1000 runs): Figures 10, 11."""
    from idlemon.simbench import bench_fdi

    p = argparse.ArgumentParser()
    bench_fdi.add_arguments(p)
    with tempfile.TemporaryDirectory() as tmp:
        args = p.parse_args(["--method", "model", "--plots", tmp, "--no-progress"])
        with contextlib.redirect_stdout(io.StringIO()):
            bench_fdi.run(args)
        got = []
        for src, dst in (("fig10_residuals_model.png", FILES[2]), ("fig11_roc_model.png", FILES[3])):
            shutil.copyfile(Path(tmp) / src, out / dst)
            got.append(out / dst)
    return got


def run(args) -> int:
    from idlemon.errors import ConfigError

    if not 640 <= args.width <= 3840:
        raise ConfigError("width", f"must be 640..3840 pixels, got {args.width}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    made = []
    if not args.no_screenshot:
        from idlemon.firmware.host.recording import screenshot_tools

        why = screenshot_tools()
        if why is not None:
            print(f"idlemon figures: no viewer picture: missing {why} (or use --no-screenshot)", file=sys.stderr)
            return 1
        made.append(_demo_screenshot(out, args.width))
    made.append(_fig3(out))
    made += _bench_figures(out)
    for path in made:
        print(f"{path}  {path.stat().st_size / 1024:.0f} kB")
    return 0
