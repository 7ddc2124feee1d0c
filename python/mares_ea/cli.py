"""Command line: ``mares-ea <command>`` (also ``python -m mares_ea``)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from . import __version__


def _design(args: argparse.Namespace) -> int:
    from . import mares

    design = mares.paper_design(method=args.method)
    print(design.report())
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    import time

    from .report import reproduce

    start = time.perf_counter()
    reproduce(args.out)
    print(
        f"wrote {args.out}/report.md, metrics.json and figures "
        f"in {time.perf_counter() - start:.1f} s",
        file=sys.stderr,
    )
    print((Path(args.out) / "report.md").read_text())
    return 0


def _usage_error(command: str, message: str) -> None:
    """Stop with argparse's exit status for a bad command line (2), in one line."""
    print(f"mares-ea {command}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def _sweep(args: argparse.Namespace) -> int:
    import time

    from . import mares
    from .eigenstructure import EigenstructureDesign
    from .montecarlo import Fixed, SweepError, Uncertainty, monte_carlo
    from .vehicle import Vehicle

    # Checked now: the sweep may run for minutes before it writes.
    if args.out and not Path(args.out).absolute().parent.is_dir():
        _usage_error("sweep", f"--out {args.out}: directory {Path(args.out).parent} does not exist")
    if args.out and Path(args.out).is_dir():
        _usage_error("sweep", f"--out {args.out} is a directory; give a file name in it")
    if args.out and args.store:
        _usage_error("sweep", "--out and --store both write the result; give one of them")
    if args.overwrite and not (args.store or args.out):
        _usage_error(
            "sweep", "--overwrite replaces an --out file or a --store dataset; give one of them"
        )
    if args.out:
        _check_output("sweep", args.out, args.design)
        if Path(args.out).exists() and not args.overwrite:
            _usage_error("sweep", f"--out {args.out} exists; pass --overwrite to replace it")
    truth = None if args.truth is None else Vehicle(args.truth)
    if args.design:
        design = EigenstructureDesign.load(args.design)
    elif truth is None or truth.name == "mares":
        design = mares.paper_design()
    else:
        # No design of the library's is REMUS's own: the paper's poles are MARES's choice.
        _usage_error(
            "sweep",
            f"--truth {truth.name} needs --design FILE: a design on its linearisation "
            f"(vehicles.{truth.name}().linearize()), written by EigenstructureDesign.save",
        )
    scenario = args.scenario
    saturation = "thrusters" if args.saturation else None
    if truth is not None:
        uncertainty = truth.uncertainty(args.relative)
        varied = [n for n, d in uncertainty.distributions.items() if not isinstance(d, Fixed)]
        what = f"the {len(varied)} hydrodynamic coefficients of the nonlinear {truth.name}"
        if args.saturation and truth.name == "mares":
            # The vehicle's own limits are the box of the generalised forces; the 10 N of
            # each thruster behind the allocation are tighter.
            saturation = mares.thruster_saturation()
    else:
        uncertainty = mares.uncertainty(args.relative)
        what = "every MARES parameter"
        try:
            uncertainty.check_design(design)
        except SweepError:  # a design on another plant: its own entries are what is uncertain
            base = design.plant.base or design.plant
            keys = [("A", i, j) for i, j in zip(*np.nonzero(base.A), strict=True)]
            keys += [("B", i, j) for i, j in zip(*np.nonzero(base.B), strict=True)]
            uncertainty = Uncertainty.for_plant(base, dict.fromkeys(keys, args.relative))
            what = f"the {len(keys)} non-zero entries of A and B"
    start = time.perf_counter()
    result = monte_carlo(
        design,
        uncertainty,
        scenario=scenario,
        n_samples=args.samples,
        seed=args.seed,
        mode=args.mode,
        workers=args.workers,
        backend=args.backend,
        progress=not args.quiet,
        saturation=saturation,
        truth=truth,
        store=args.store,
        overwrite=bool(args.store) and args.overwrite,
    )
    elapsed = time.perf_counter() - start
    flown = "" if truth is None else f", flown on the nonlinear {truth.name}"
    if args.store:
        print(f"wrote the Parquet dataset {args.store} (SweepResult.open)", file=sys.stderr)
    print(
        f"{args.samples} samples, +/-{100 * args.relative:g} % on {what}, "
        f"mode {args.mode}, scenario {args.scenario or 'none'}, seed {args.seed}{flown}: "
        f"{elapsed:.2f} s ({args.samples / elapsed:,.0f} samples/s)"
    )
    # The summary first: a sweep of minutes is not lost entirely if the file cannot be written.
    print(result.summary(), flush=True)
    if args.out:
        result.save(args.out)
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _check_output(command: str, out: str, design: str | None) -> None:
    """Refuse, before any work, an output that would replace the input design or that
    cannot be written."""
    path = Path(out)
    if design is not None and path.exists() and Path(design).exists() and path.samefile(design):
        _usage_error(command, f"--out {out} is the --design file; give another name")
    parent = path.absolute().parent
    if parent.is_dir() and not os.access(parent, os.W_OK):
        _usage_error(command, f"--out {out}: directory {parent} is not writable")


def _follow(args: argparse.Namespace) -> int:
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import bottom, mares

    seabed = bottom.Seabed.parse(args.profile)
    altimeter = bottom.Altimeter(
        tilts_deg=tuple(args.beam or (0.0,)),
        noise_std=args.noise,
        outlier=args.outliers,
        dropout=args.dropouts,
    )
    guidance = bottom.ReferenceGenerator(look_ahead=args.look_ahead)
    design = mares.surge_hold_design() if args.design == "surge-hold" else mares.paper_design()
    saturation = mares.thruster_saturation() if args.saturation else None
    out = Path(args.out)
    if args.samples is not None:
        from .montecarlo import monte_carlo

        sweep = monte_carlo(
            design,
            mares.uncertainty(args.relative),
            scenario=bottom.FollowScenario(
                seabed, args.altitude, args.duration, altimeter, guidance=guidance
            ),
            n_samples=args.samples,
            seed=args.seed,
            saturation="thrusters" if args.saturation else None,
            progress=not args.quiet,
        )
        out.mkdir(parents=True, exist_ok=True)
        sweep.save(out / "sweep.npz")
        print(
            f"{args.samples} runs over {args.profile} at {args.altitude:g} m, +/-"
            f"{100 * args.relative:g} % on every MARES parameter, seed {args.seed}"
        )
        print(sweep.summary())
        print(f"wrote {out}/sweep.npz", file=sys.stderr)
        return 0
    result = bottom.follow(
        design,
        seabed,
        altitude=args.altitude,
        duration=args.duration,
        altimeter=altimeter,
        guidance=guidance,
        saturation=saturation,
        seed=args.seed,
    )
    out.mkdir(parents=True, exist_ok=True)
    fig, (top, low) = plt.subplots(2, 1, figsize=(10, 7), height_ratios=(3, 2))
    result.plot_path(top)
    top.set_title(
        f"MARES ({args.design} design) following {args.profile} at {args.altitude:g} m altitude"
    )
    result.plot_altitude(low)
    fig.tight_layout()
    fig.savefig(out / "follow.png", dpi=120)
    plt.close(fig)
    metrics = {
        "profile": args.profile,
        "design": args.design,
        "altitude": args.altitude,
        "duration": args.duration,
        "seed": args.seed,
        "metrics": result.metrics.as_dict(),
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    m = result.metrics
    print(
        f"{args.profile}, altitude {args.altitude:g} m, {args.duration:g} s: altitude error "
        f"RMS {m.altitude_error_rms:.3f} m, max {m.altitude_error_max:.3f} m; min altitude "
        f"{m.min_altitude:.3f} m ({'HIT THE BOTTOM' if m.hit_bottom else 'no strike'}); "
        f"{m.rejected} of {m.echoes} echoes rejected; lost {m.lost_time:.1f} s; "
        f"{m.distance:.1f} m flown"
    )
    print(f"wrote {out}/follow.png and {out}/metrics.json", file=sys.stderr)
    return 0


def _export(args: argparse.Namespace) -> int:
    from . import mares
    from .eigenstructure import EigenstructureDesign

    _check_output("export", args.out, args.design)
    design = EigenstructureDesign.load(args.design)
    saturation = mares.thruster_saturation() if args.thrusters else None
    written = design.export(
        args.out,
        args.format,
        Ts=args.Ts,
        saturation=saturation,
        delay=args.delay,
        anti_windup=args.anti_windup,
        anti_windup_gain=args.anti_windup_gain,
        feedforward=args.feedforward,
        feedforward_tau=args.feedforward_tau,
    )
    print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mares-ea",
        description="Eigenstructure-assignment design, simulation and Monte Carlo sweeps "
        "for the MARES AUV pitch-depth controller.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("design", help="design the paper's controller and print its report")
    p.add_argument("--method", choices=("cls", "projection"), default="cls")
    p.set_defaults(func=_design)

    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper (design, Figs. 3-5, claims, second integrator, saturation)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.set_defaults(func=_reproduce)

    p = sub.add_parser(
        "sweep",
        help="Monte Carlo robustness sweep of the paper's controller over model uncertainty",
        description="Sweep the paper's controller (or --design FILE) over uniform +/- RELATIVE "
        "uncertainty on each of the 11 MARES physical parameters (for a design on another "
        "plant: on each non-zero entry of its A and B). With --truth VEHICLE the sweep is on "
        "the nonlinear vehicle instead: +/- RELATIVE on each of its hydrodynamic coefficients, "
        "each sample trimmed at the vehicle's nominal speed, its linearisation giving the "
        "spectrum and every scenario flown on its nonlinear dynamics (--truth mares defaults "
        "to the paper's design; --truth remus100 needs --design FILE, a design on "
        "vehicles.remus100().linearize()). Without --scenario only the closed-loop "
        "spectrum is computed (stability, damping); with one, every sample is also simulated "
        "and its time-domain metrics recorded. Prints the summary; --out writes the result.",
    )
    p.add_argument(
        "--design",
        metavar="FILE",
        help="sweep this design (written by EigenstructureDesign.save) instead of the paper's",
    )
    p.add_argument(
        "--samples", type=int, default=10_000, metavar="N", help="number of samples (10000)"
    )
    p.add_argument(
        "--relative", type=float, default=0.2, help="uniform +/- fraction, 0..1 (default 0.2)"
    )
    p.add_argument(
        "--mode",
        choices=("fixed", "redesign"),
        default="fixed",
        help="fixed (default): the nominal gain on every sample; redesign: EA redone per sample",
    )
    p.add_argument(
        "--scenario",
        choices=("depth_step", "slope"),
        default=None,
        help="simulate each sample in this scenario (default: spectrum only)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the per-sample random streams (default 0)"
    )
    p.add_argument("--workers", type=int, default=None, help="threads (default: all cores)")
    p.add_argument(
        "--backend",
        choices=("local", "dask"),
        default="local",
        help="local threads (default) or a Dask LocalCluster",
    )
    p.add_argument(
        "--truth",
        choices=("mares", "remus100"),
        default=None,
        help="sweep the coefficients of this nonlinear vehicle and fly it (default: the "
        "linear model)",
    )
    p.add_argument(
        "--saturation",
        action="store_true",
        help="apply the 10 N thruster limits (--truth remus100: its thrust and stern-plane limits)",
    )
    p.add_argument("--out", metavar="FILE", help="write the result (.npz, SweepResult.load)")
    p.add_argument(
        "--store",
        metavar="DIR",
        help="stream the results to a Parquet dataset in DIR instead of holding them in "
        "memory (for sweeps larger than memory; SweepResult.open, pandas, polars or Dask read "
        "it; needs pip install 'mares-ea[store]')",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the --out file or the sweep dataset already in --store",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_sweep)

    p = sub.add_parser(
        "follow",
        help="fly the paper's controller over a seabed with altimeter, estimator and guidance",
        description="Bottom following in closed loop: the paper's controller flies MARES at "
        "--altitude over the seabed --profile, with depth and pitch references from a Kalman "
        "bottom estimate built from altimeter echoes. Writes follow.png (path over the true "
        "and estimated seabed, altitude vs time) and metrics.json to --out; prints a summary.",
    )
    p.add_argument(
        "--profile",
        default="slope:15",
        help="flat[:DEPTH], slope:DEG, step:HEIGHT[@X], sinusoid:AMPLITUDE,WAVELENGTH, "
        "random:RMS[,SEED] or csv:PATH (default slope:15)",
    )
    p.add_argument("--altitude", type=float, default=2.0, help="desired altitude, m (default 2)")
    p.add_argument(
        "--design",
        choices=("paper", "surge-hold"),
        default="paper",
        help="paper (default): Tables 2-3; surge-hold: plus an integrator on the surge "
        "perturbation, so the forward speed does not drift with depth",
    )
    p.add_argument("--duration", type=float, default=60.0, help="run length, s (default 60)")
    p.add_argument(
        "--beam",
        type=float,
        action="append",
        metavar="DEG",
        help="beam tilt from the body's down axis, degrees forward; repeat for more beams "
        "(default one beam at 0)",
    )
    p.add_argument("--noise", type=float, default=0.03, help="range noise std, m (default 0.03)")
    p.add_argument("--outliers", type=float, default=0.0, help="outlier probability per ping")
    p.add_argument("--dropouts", type=float, default=0.0, help="dropout probability per ping")
    p.add_argument("--look-ahead", type=float, default=0.0, help="look-ahead distance, m")
    p.add_argument("--saturation", action="store_true", help="apply the 10 N thruster limits")
    p.add_argument("--seed", type=int, default=0, help="sensor (and sweep) seed (default 0)")
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        metavar="N",
        help="instead of one run, a Monte Carlo sweep of N runs, each with its own model "
        "parameters (+/- --relative), sensor noise and, for random terrain, terrain; prints "
        "P(bottom strike) and altitude-error quantiles and writes sweep.npz",
    )
    p.add_argument(
        "--relative", type=float, default=0.2, help="sweep: uniform +/- fraction (default 0.2)"
    )
    p.add_argument("--quiet", action="store_true", help="sweep: no progress bar")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.set_defaults(func=_follow)

    p = sub.add_parser(
        "export",
        help="export a design's sampled controller for the vehicle (JSON or C99)",
        description="Write the sampled controller of --design FILE (written by "
        "EigenstructureDesign.save) with control period --Ts: as JSON data (--format json) "
        "or as a dependency-free C99 NAME.h/NAME.c pair with NAME_init and NAME_step "
        "(--format c, --out DIR/NAME). A linear design reads and commands the deviations "
        "of its plant; one on Vehicle.linearize() absolute values around its trim.",
    )
    p.add_argument("--design", required=True, metavar="FILE", help="the design file")
    p.add_argument("--format", choices=("json", "c"), required=True)
    p.add_argument("--out", required=True, metavar="PATH", help="the JSON file, or DIR/NAME for C")
    # No default: the period belongs to the vehicle's computer, not to the design.
    p.add_argument("--Ts", type=float, required=True, help="control period, s (e.g. 0.1)")
    p.add_argument(
        "--delay",
        type=int,
        default=0,
        metavar="D",
        help="measurement delay in whole control periods (default 0)",
    )
    p.add_argument(
        "--thrusters",
        action="store_true",
        help="limit to MARES's 10 N thrusters behind its allocation",
    )
    p.add_argument(
        "--anti-windup",
        choices=("back_calculation", "conditioning"),
        default=None,
        help="keep the integrators from winding up while the limits clip the command",
    )
    p.add_argument(
        "--anti-windup-gain",
        type=float,
        default=None,
        metavar="KB",
        help="back-calculation gain Kb, 1/s (default: mares_ea.simulate.ANTI_WINDUP_GAIN)",
    )
    p.add_argument(
        "--feedforward",
        nargs="?",
        const=True,
        default=False,
        choices=["ramp", "model"],
        help="two-degree-of-freedom ramp feedforward (step then reads references and rates); "
        "--feedforward ramp: its ramp law, F0 on the references' ramp part, which the "
        "controller integrates from the rates; --feedforward model: its model law, with "
        "--feedforward-tau",
    )
    p.add_argument(
        "--feedforward-tau",
        type=float,
        default=None,
        metavar="TAU",
        help="the model law's time constant, s (with --feedforward model)",
    )
    p.set_defaults(func=_export)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (e.g. `| head`): stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except (ValueError, OSError) as exc:
        if isinstance(exc, OSError) and exc.strerror:
            # As Unix tools write it ("PATH: No such file or directory"), not Python's repr.
            message = f"{exc.filename}: {exc.strerror}" if exc.filename else exc.strerror
        else:
            message = _in_flags(str(exc), _FLAGS_OF_ARGUMENTS.get(args.command, ()))
        print(f"mares-ea {args.command}: error: {message}", file=sys.stderr)
        return 1


# The API arguments a command sets from its options, as its user knows them: whole phrases
# of the messages, so that a path in the same message is left alone (unless it holds one of
# the phrases itself).
_SWEEP_FLAGS = (
    ("pass overwrite=True", "pass --overwrite"),
    ("again with overwrite=True", "again with --overwrite"),
    ("with store='DIR'", "with --store DIR"),
    ("backend='dask' needs", "--backend dask needs"),
    ("n_samples must be", "--samples must be"),
    ("workers must be", "--workers must be"),
    ("relative uncertainty must be", "--relative must be"),
    # The command line has no way to give a distribution: only the range is advice.
    ("; give Uniform(low, high) for such a range", ""),
)
_FLAGS_OF_ARGUMENTS: dict[str, tuple[tuple[str, str], ...]] = {
    "sweep": _SWEEP_FLAGS,
    "follow": _SWEEP_FLAGS,
    "export": (
        (
            "feedforward='model' needs feedforward_tau",
            "--feedforward model needs --feedforward-tau",
        ),
        (
            "feedforward_tau is the model law's time constant (feedforward='model'), not of "
            "feedforward=False",
            "--feedforward-tau is the model law's time constant: pass --feedforward model",
        ),
        (
            "feedforward_tau is the model law's time constant (feedforward='model'), not of "
            "feedforward=True",
            "--feedforward-tau is the model law's time constant: pass --feedforward model, "
            "not a bare --feedforward",
        ),
        (
            "feedforward_tau is the model law's time constant (feedforward='model'), not of "
            "feedforward='ramp'",
            "--feedforward-tau is the model law's time constant: pass --feedforward model, "
            "not ramp",
        ),
        (
            "anti_windup_gain needs an anti-windup law: pass anti_windup='back_calculation'",
            "--anti-windup-gain needs an anti-windup law: pass --anti-windup back_calculation",
        ),
        (
            "anti_windup='conditioning' has no gain",
            "--anti-windup conditioning has no gain",
        ),
        (
            "drop anti_windup_gain or use anti_windup='back_calculation'",
            "drop --anti-windup-gain or use --anti-windup back_calculation",
        ),
        ("anti_windup_gain must be", "--anti-windup-gain must be"),
        ("delay must be", "--delay must be"),
        ("the control period Ts must be", "--Ts, the control period, must be"),
    ),
}


def _in_flags(message: str, phrases: Sequence[tuple[str, str]]) -> str:
    """An error's message with the API's argument names replaced by the command's options."""
    for argument, flag in phrases:
        message = message.replace(argument, flag)
    return message
