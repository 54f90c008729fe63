"""The ``gelnet`` command line (also ``python -m gelnet``).

Subcommands:

- ``gelnet info FILE``: frames, particles, types and box of a trajectory.
- ``gelnet contacts FILE``: the contact network of one frame as a bond table (CSV or parquet).
- ``gelnet simulate``: run a simulation scene (see :mod:`gelnet.sim`).
- ``gelnet analyze FILE --out DIR``: bond classes, summaries, modulus split (and yielding with
  ``--reference``) of one frame: bonds.csv/.parquet, summary.json, labels.gsd (:func:`gelnet.analyze`).
- ``gelnet report DIR [DIR ...] --out OUT``: the paper's figures as PNG and an HTML page.
- ``gelnet demo``: make the small demo gel and analyse it (the README's first command).
- ``gelnet selftest [--engine embedded|lammps|hoomd] [--quick]``: an engine's pair forces against the CM-DPD
  formulas and a small gel run (exit 0 pass, 1 fail, 2 engine not available).

Exit codes: 0 success, 1 a gelnet error (bad input, unreadable file, unusable destination; one line on
stderr, never a traceback), 2 bad command-line usage, 130 interrupted (Ctrl-C; one line on stderr).
Every destination (``--out``) is checked before any work; output directories are all-or-nothing
(:func:`gelnet._atomic.atomic_directory`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from ._atomic import check_output_dir, check_output_file, write_table
from ._version import __version__

__all__ = ["main"]


def _say(args, *msg):
    if not getattr(args, "quiet", False):
        print(*msg, file=sys.stderr, flush=True)


def _radius_arg(text: str):
    """--radius: a float, or 'NAME=R,NAME=R' (a mapping type name -> radius, as radius= takes)."""
    try:
        return float(text)
    except ValueError:
        pass
    out = {}
    for part in text.split(","):
        name, eq, value = part.partition("=")
        try:
            if not eq or not name.strip():
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is neither a number nor a list of type=radius pairs like 'S=1,L=2'") from None
    return out


def _reader_options(args) -> dict:
    opts = {}
    if getattr(args, "radius", None) is not None:
        opts["radius"] = args.radius
    if getattr(args, "format", None):
        opts["format"] = args.format
    return opts


def _read(args):
    from . import io

    opts = _reader_options(args)
    fmt = opts.pop("format", None)
    return io.read_frame(args.file, index=args.frame, format=fmt, **opts)


# ---------------------------------------------------------------------- subcommands
def _cmd_info(args) -> int:
    from . import io

    opts = _reader_options(args)
    fmt = opts.pop("format", None)
    with io.open(args.file, format=fmt, **opts) as traj:
        n = len(traj)
        first = traj[0] if n else None
        info = {"file": str(args.file), "frames": n}
        if first is not None:
            last = traj[-1]
            info.update(
                particles=first.n_particles,
                types=list(first.types),
                box_first=first.box.to_hoomd(),
                periodic=list(first.box.periodic),
                box_last=last.box.to_hoomd(),
                step_first=first.step,
                step_last=last.step,
                strain_last=last.strain,
                radii=sorted(set(float(r) for r in first.radii)),
            )
    print(json.dumps(info, indent=2))
    return 0


def _cmd_contacts(args) -> int:
    from .topology import contact_network

    if args.out:
        check_output_file(args.out, table=True)
    frame = _read(args)
    t0 = time.perf_counter()
    net = contact_network(frame, delta=args.delta)
    _say(args, f"{net!r} in {time.perf_counter() - t0:.2f} s")
    df = net.to_dataframe()
    if args.out:
        write_table(df, Path(args.out))
        _say(args, f"wrote {args.out}")
    else:
        df.to_csv(sys.stdout, index=False)
    return 0


ALL_CLASSES = ("tetrahedra", "bipyramids", "ebc", "bridges")


def _parse_classes(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    names = tuple(c.strip() for c in text.split(",") if c.strip())
    unknown = [c for c in names if c not in ALL_CLASSES]
    if unknown:
        from .errors import InvalidInputError

        raise InvalidInputError(f"Unknown bond class {unknown[0]!r} in --classes; known classes: {', '.join(ALL_CLASSES)}.")
    return names


def analyze_frame(frame, out: Path, *, delta: float, seed, quiet: bool = True, classes=None, mechanics: bool = True,
                  cache=True, cluster_options=None, quench: bool = False) -> dict:
    """Bond classes, summaries and modulus split of one frame (:func:`gelnet.analyze`), written under ``out``.

    Returns the summary dict (also written to ``out/summary.json``).
    """
    from .analysis import analyze

    a = analyze(frame, classes=ALL_CLASSES if classes is None else classes, delta=delta, seed=seed,
                mechanics=mechanics, quench=quench, cache=cache, progress=not quiet, cluster_options=cluster_options)
    a.write(out)
    return a.to_dict()


def _cache_arg(args):
    if getattr(args, "no_cache", False):
        return False
    return args.cache if getattr(args, "cache", None) else True


def _cmd_analyze(args) -> int:
    from .analysis import analyze

    from .analysis.study import OUTPUT_FILES

    classes = _parse_classes(args.classes)
    out = check_output_dir(Path(args.out), owned=OUTPUT_FILES)
    opts = _reader_options(args)
    fmt = opts.pop("format", None)
    if fmt:
        opts["format"] = fmt
    cluster_options = {}
    if args.cluster_options:
        try:
            cluster_options = dict(json.loads(args.cluster_options))
        except (ValueError, TypeError) as exc:
            from .errors import InvalidInputError

            raise InvalidInputError(f"--cluster-options must be a JSON object, e.g. '{{\"k_max\": 20}}'. Got {args.cluster_options!r} ({exc}).") from None
    if args.cluster_preset:
        cluster_options["preset"] = args.cluster_preset
    if args.cluster_seeds is not None:
        cluster_options["n_seeds"] = args.cluster_seeds
        if args.cluster_seeds > 1 and args.jobs is not None:
            cluster_options.setdefault("n_jobs", args.jobs)
    if args.cluster_method:
        cluster_options["method"] = args.cluster_method
    cluster_options = cluster_options or None
    a = analyze(
        args.file, frame=args.frame, classes=ALL_CLASSES if classes is None else classes, delta=args.delta,
        seed=args.seed, mechanics=not args.no_mechanics, quench=args.quench, reference=args.reference, yield_threshold=args.yield_threshold, cache=_cache_arg(args),
        progress=not args.quiet, cluster_options=cluster_options, open_options=opts or None,
        backend=args.backend, n_jobs=args.jobs,
    )
    paths = a.write(out)
    s = a.to_dict()
    _say(args, f"{s['particles']} particles, {s['bonds']} bonds, classes {', '.join(s['classes']) or '-'}"
         + (f"; G_A = {s['modulus']['G_A']:.4g}, G_NA = {s['modulus']['G_NA']:.4g}" if "modulus" in s else "")
         + (f"; unavailable: {', '.join(s['unavailable'])}" if s["unavailable"] else "")
         + f" ({s['seconds']:.1f} s)")
    _say(args, f"wrote {', '.join(sorted(paths))} in {out}")
    return 0


def _cmd_report(args) -> int:
    from .report import render
    from .report._figures import REPORT_FILES, REPORT_SUFFIXES

    check_output_dir(Path(args.out), owned=REPORT_FILES, owned_suffixes=REPORT_SUFFIXES)
    res = render(args.dirs, args.out, labels=args.labels.split(",") if args.labels else None)
    _say(args, f"wrote {len(res.figures)} figures and {res.html} ({', '.join(res.figures)})")
    if res.missing:
        _say(args, "not drawn (no data): " + "; ".join(f"{k}: {v}" for k, v in res.missing.items()))
    return 0


def _cmd_simulate(args, rest) -> int:
    try:
        from .sim import main_simulate
    except ImportError:
        print("gelnet simulate: the simulation module is not available in this installation.", file=sys.stderr)
        return 1
    return int(main_simulate(rest) or 0)


def _cmd_selftest(args) -> int:
    """``gelnet selftest``: exit 0 pass, 1 a check failed, 2 the engine is not available here."""
    from .sim import selftest

    return int(selftest(args.engine, quick=args.quick).exit_code)


def _cmd_demo(args) -> int:
    from . import _warmup

    from .analysis.study import OUTPUT_FILES

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        check_output_dir(out)  # raises: an existing file
    sim_out = out / "sim"
    if sim_out.exists() and not sim_out.is_dir():
        check_output_dir(sim_out)
    check_output_dir(out / "analysis", owned=OUTPUT_FILES)
    seed = [] if args.seed is None else ["--seed", str(args.seed)]
    # compile the analysis kernels on the second core while the simulation runs on the first (_warmup.py)
    warmup = _warmup.start()
    try:
        rc = _cmd_simulate(args, ["--scene", "demo", "--out", str(sim_out), *seed, "--resume"] + (["--quiet"] if args.quiet else []))
        if rc:
            return rc
        trajs = sorted(sim_out.rglob("trajectory.gsd"), key=lambda p: p.stat().st_mtime)
        if not trajs:
            print(f"gelnet demo: the simulation wrote no GSD trajectory under {sim_out}.", file=sys.stderr)
            return 1
        # the last frame; the trajectory gives the gel's age in units of its percolation time. It is a
        # thermal frame: quench it so that the modulus split is the paper's athermal one
        summary = analyze_frame(trajs[-1], out / "analysis", delta=args.delta, seed=0 if args.seed is None else args.seed,
                                quiet=args.quiet, quench=True)
    finally:
        if warmup is not None:
            if warmup.poll() is None:
                warmup.terminate()
            try:  # reap it: an unreaped child is a ResourceWarning when its Popen is collected
                warmup.wait(timeout=10)
            except subprocess.TimeoutExpired:
                warmup.kill()
                warmup.wait()
    print(json.dumps(summary, indent=2, default=str))
    _say(args, f"demo gel: {trajs[-1]}; analysis: {out / 'analysis'}")
    return 0


def _int_list(text: str, flag: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        from .errors import InvalidInputError

        raise InvalidInputError(f"{flag} takes comma-separated integers, e.g. 0,1,2. Got {text!r}.") from None


def _cmd_reproduce(args) -> int:
    from .reproduce import reproduce

    r = reproduce(args.out, scale=args.scale, systems=[s.strip() for s in args.systems.split(",") if s.strip()],
                  sim_seeds=_int_list(args.sim_seeds, "--sim-seeds"),
                  cluster_seeds=_int_list(args.cluster_seeds, "--cluster-seeds"), engine=args.engine,
                  cluster_options=None if args.cluster_preset is None else {"preset": args.cluster_preset},
                  jobs=args.jobs, progress=not args.quiet, say=(lambda m: None) if args.quiet else (lambda m: print(m, file=sys.stderr)))
    counts = r.findings["verdict"].value_counts().to_dict()
    print(f"findings: {r.out / 'findings.csv'} ({', '.join(f'{v} {k}' for k, v in counts.items())}); "
          f"gelnet report {r.out} --out {r.out / 'report'} shows them with the figures")
    return 0


# ---------------------------------------------------------------------- parser
class _EngineNames:
    """``--engine`` choices: the engine registry (gelnet.sim.engines.ENGINES), imported only when an --engine is
    checked or help is printed (gelnet.sim is not imported to build the parser)."""

    def _names(self):
        from .sim.engines import ENGINES

        return ENGINES

    def __contains__(self, name):
        return name in self._names()

    def __iter__(self):
        return iter(self._names())


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gelnet", description="Structure and mechanics of colloidal gels.")
    ap.add_argument("--version", action="version", version=f"gelnet {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")

    def reader_args(p):
        p.add_argument("file", help="trajectory or table (GSD, anything MDAnalysis/mdtraj reads, CSV/parquet)")
        p.add_argument("--format", default=None, help="reader name, overriding detection")
        p.add_argument("--radius", type=_radius_arg, default=None,
                       help="particle radius for formats without radii: a number, or per type 'S=1,L=2'")

    p = sub.add_parser("info", help="summarise a trajectory")
    reader_args(p)

    p = sub.add_parser("contacts", help="contact network of one frame as a bond table")
    reader_args(p)
    p.add_argument("--frame", type=int, default=-1, help="frame index (default: last)")
    p.add_argument("--delta", type=float, default=0.05, help="contact threshold on the surface gap (default 0.05)")
    p.add_argument("--out", default=None, help="output .csv/.tsv/.parquet (default: CSV on stdout)")
    p.add_argument("--quiet", action="store_true")

    p = sub.add_parser("analyze", help="bond classes of one frame")
    reader_args(p)
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--frame", type=int, default=-1)
    p.add_argument("--delta", type=float, default=0.05)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--classes", default=None, help=f"comma-separated bond classes (default all: {','.join(ALL_CLASSES)})"
    )
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--reference", type=int, default=None,
                   help="reference (quiescent) frame: also analyse yielding over the later frames")
    p.add_argument("--yield-threshold", type=float, default=None,
                   help="gap beyond which a quiescent bond is broken (default: 3/kappa of the shear stage in the "
                        "scene.toml beside the trajectory, else --delta)")
    p.add_argument("--no-mechanics", action="store_true", help="skip the shear modulus (G_A, G_NA)")
    p.add_argument("--quench", action="store_true",
                   help="energy-minimise the frame first (athermal modulus of a thermal simulation frame)")
    p.add_argument("--cluster-preset", default=None, choices=("paper", "fast", "calibrated"),
                   help="clustering settings for the bridges class (default: calibrated, which won on the "
                        "planted-gel benchmark; see docs/clusters.md)")
    p.add_argument("--cluster-seeds", type=int, default=None,
                   help="run the clustering with this many seeds: consensus partition and a bridge_confidence column")
    p.add_argument("--cluster-method", default=None, choices=("gmm", "leiden", "louvain"),
                   help="partition method for the bridges (default gmm, the paper's; leiden/louvain: modularity)")
    p.add_argument("--cluster-options", default=None,
                   help='JSON object of gelnet.topology.clusters options, e.g. \'{"k_max": 40, "umap_epochs": 200}\'')
    p.add_argument("--cache", default=None, help="cache directory (default $GELNET_CACHE_DIR or ~/.cache/gelnet)")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the cache")
    p.add_argument("--backend", default="serial", choices=("serial", "processes", "dask"),
                   help="frame backend of the yielding analyses")
    p.add_argument("--jobs", type=int, default=None,
                   help="worker processes for --backend processes, and for the seeds of --cluster-seeds (same result)")

    p = sub.add_parser("report", help="figures (PNG) and an HTML page from one or more analysis directories")
    p.add_argument("dirs", nargs="+", help="directories written by gelnet analyze (several: side-by-side comparison)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--labels", default=None, help="comma-separated names of the systems (default: directory names)")
    p.add_argument("--quiet", action="store_true")

    sub.add_parser("simulate", help="run a simulation scene (gelnet simulate --help)", add_help=False)

    p = sub.add_parser("selftest", help="check an engine's forces against the CM-DPD formulas and run a small gel")
    p.add_argument("--engine", default="embedded", choices=_EngineNames())
    p.add_argument("--quick", action="store_true", help="a smaller, shorter smoke run")

    p = sub.add_parser("demo", help="make the small demo gel and analyse it")
    p.add_argument("--out", default="gelnet-demo", help="output directory (default ./gelnet-demo)")
    p.add_argument("--seed", type=int, default=None,
                   help="simulation seed (default: the demo scene's, which makes gelnet.datasets.demo_gel()) and analysis seed (default 0)")
    p.add_argument("--delta", type=float, default=0.05)
    p.add_argument("--quiet", action="store_true")

    p = sub.add_parser("reproduce", help="the paper's three systems: simulate, analyse, findings table")
    p.add_argument("--out", required=True, help="output directory (a rerun resumes and reuses what is done)")
    p.add_argument("--scale", default="reduced", choices=("reduced", "full"))
    p.add_argument("--systems", default="small,bimodal,large", help="comma-separated subset of small,bimodal,large")
    p.add_argument("--sim-seeds", default="1,2", help="comma-separated simulation seeds")
    p.add_argument("--cluster-seeds", default="0,1,2", help="comma-separated clustering seeds")
    p.add_argument("--cluster-preset", default=None, choices=("paper", "fast", "calibrated"),
                   help="clustering preset of the analyses (default fast: the paper's resolution, measured "
                        "against paper = the authors' settings in docs/reproduction.md)")
    p.add_argument("--engine", default="embedded", choices=_EngineNames())
    p.add_argument("--jobs", type=int, default=None,
                   help="simulations run side by side, one process each (default: one per core)")
    p.add_argument("--quiet", action="store_true")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``gelnet`` console script."""
    from .errors import GelnetError

    argv = list(sys.argv[1:] if argv is None else argv)
    ap = _parser()
    if argv and argv[0] == "simulate":
        args, rest = ap.parse_known_args(argv[:1])
        handler = lambda: _cmd_simulate(args, argv[1:])  # noqa: E731
    else:
        args = ap.parse_args(argv)
        if args.command is None:
            ap.print_help()
            return 2
        handler = {"info": _cmd_info, "contacts": _cmd_contacts, "analyze": _cmd_analyze, "report": _cmd_report,
                   "demo": _cmd_demo, "selftest": _cmd_selftest, "reproduce": _cmd_reproduce}[args.command]
        handler = (lambda h: (lambda: h(args)))(handler)
    try:
        return handler()
    except (GelnetError, OSError) as exc:
        # OSError: a missing file, a full disk, a permission denied -- one line, never a traceback
        print(f"gelnet {args.command}: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"gelnet {args.command}: interrupted (Ctrl-C); outputs are all-or-nothing, so nothing half-written "
              f"is left: rerun the same command to finish.", file=sys.stderr)
        return 130
    except SystemError as exc:
        # numba's dispatcher turns a Ctrl-C that lands inside a compiled kernel into a SystemError chained to
        # the KeyboardInterrupt
        if _interrupted(exc):
            print(f"gelnet {args.command}: interrupted (Ctrl-C); rerun the same command to finish.", file=sys.stderr)
            return 130
        raise


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


def _interrupted(exc) -> bool:
    """Whether ``exc`` is, or was caused by, a KeyboardInterrupt (:func:`gelnet.errors.is_interrupt`)."""
    from .errors import is_interrupt

    return is_interrupt(exc)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
