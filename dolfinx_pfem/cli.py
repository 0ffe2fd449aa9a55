"""Command line: ``dolfinx-pfem run | resume | study | report | check | cases | keys``.

Exit status: 0 success, 2 bad input (:class:`~dolfinx_pfem.errors.ConfigError`, nothing
left behind), 1 a run that failed numerically (:class:`~dolfinx_pfem.errors.SimulationError`,
what was written is kept), 128 + the signal's number a run stopped by SIGTERM or SIGINT (Ctrl-C) at its next
remesh, with its summary so far and a checkpoint to resume from (:class:`~dolfinx_pfem.errors.Interrupted`: 143,
130), 130 interrupted at once (a second signal, or one outside the time loop). Under ``mpirun`` a failure on one
rank aborts the whole job (``MPI_Abort``): the other ranks would otherwise wait in their next collective call for
ever.

Only ``run``, ``resume``, ``study`` and ``report`` import the scenes (and so DOLFINx and mpi4py); ``check``,
``cases`` and ``keys`` need nothing beyond the standard library and ``tomli_w``.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
from pathlib import Path
from typing import Sequence

from dolfinx_pfem import __version__
from dolfinx_pfem.errors import ConfigError, Interrupted, SimulationError


def _env_rank() -> int:
    """This process's MPI rank, read from the launcher's environment (no mpi4py import)."""
    for var in ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK", "MV2_COMM_WORLD_RANK"):
        if var in os.environ:
            try:
                return int(os.environ[var])
            except ValueError:
                pass
    return 0


def _add_set(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one case value (TOML literal, else a bare string); repeatable")


def _add_run_directory(sub, name: str, summary: str, description: str, directory: str) -> None:
    """A subcommand that works on one run directory DIR."""
    sub.add_parser(name, help=summary, description=description).add_argument(
        "rundir", metavar="DIR", type=Path, help=directory)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dolfinx-pfem",
        description="Particle Finite Element Method for dense granular flows (DOLFINx 0.5.2).")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="run a case", description="Run a case and write its results into DIR.")
    p.add_argument("case", metavar="CASE", help="built-in case name (see `cases`) or path to a .toml file")
    p.add_argument("--out", metavar="DIR", type=Path, default=None,
                   help="output directory (default: results/<case name>)")
    _add_set(p)
    p.add_argument("--error-bar", action="store_true",
                   help="also run the case on two coarser meshes (DIR/error-bar/) and give each headline number its "
                        "grid-convergence index: summary.json's error_bar, DIR/error_bar.csv and .png")
    p.add_argument("--refinement-ratio", metavar="R", type=float, default=None,
                   help="with --error-bar: mesh size ratio between the three meshes (default √2)")

    _add_run_directory(sub, "resume", "continue an interrupted run from its checkpoint",
                       "Continue the run in DIR from DIR/checkpoint.pkl (written at a remesh every [output] "
                       "checkpoint_minutes) with DIR/case.toml, on any number of ranks; the run's tables continue "
                       "from the checkpoint's time and its figures and summary are written at the end as for `run`.",
                       "the interrupted run's directory (written by `run`)")

    p = sub.add_parser("check", help="validate a case without running it")
    p.add_argument("case", metavar="CASE", help="built-in case name or path to a .toml file")
    _add_set(p)
    p.add_argument("--print", dest="print_toml", action="store_true",
                   help="print the resolved case (every default filled in)")

    from dolfinx_pfem.accuracy import ACCURACY_STUDIES  # standard library only: no MPI or DOLFINx
    from dolfinx_pfem.studies import STUDIES

    listing = "\n".join(f"  {s.name:<19} {s.description} (base case: {s.base})" for s in STUDIES.values()) + \
        f"\n  {'stability':<19} four schemes x three problems x fixed time steps x three meshes: where each " \
        "scheme fails (--values: the time steps, s)\n" + \
        "\n".join(f"  {a.name:<19} {a.description} (base case: {a.base})" for a in ACCURACY_STUDIES.values())
    p = sub.add_parser("study", help="run a parameter study of the silo or the mill (a list of runs, one table, "
                                     "figures)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Run one of the parameter studies: one run per value of the varied key, each "
                                   "in DIR/<run>/, then DIR/<NAME>.csv (headline numbers) and DIR/<NAME>_*.png.",
                       epilog=f"studies:\n{listing}")
    p.add_argument("name", metavar="NAME", help=f"the study: {', '.join([*STUDIES, 'stability', *ACCURACY_STUDIES])}")
    p.add_argument("--case", metavar="CASE", default=None,
                   help="base case (built-in name or .toml path; default: the study's base case, listed below)")
    p.add_argument("--out", metavar="DIR", type=Path, default=None,
                   help="output directory (default: results/study-<NAME>)")
    p.add_argument("--values", metavar="V1,V2,...", default=None,
                   help="values of the varied key instead of the study's (in the key's own unit)")
    p.add_argument("--reuse", action="store_true",
                   help="keep a run whose directory already holds its summary.json for the same case.toml, "
                        "continue one that holds a checkpoint (resume an interrupted study, add values to a "
                        "finished one)")
    p.add_argument("--jobs", metavar="N", type=int, default=None,
                   help="run N cases at once, each a process of its own with one BLAS thread (default 1: one "
                        "after the other in this process); not under mpirun")
    p.add_argument("--plan", metavar="DIR", type=Path, default=None,
                   help="run nothing: validate every case, write DIR/<run>/case.toml and DIR/commands.txt (one "
                        "shell command per run, for xargs -P or a SLURM job array)")
    p.add_argument("--collect", metavar="DIR", type=Path, default=None,
                   help="run nothing: write the table, record and figures of the runs planned in DIR by --plan "
                        "(exit 1 naming the runs that failed or have not finished)")
    p.add_argument("--problems", metavar="P1,P2", default=None,
                   help="stability only: the problems to map (default: column,silo,mill)")
    p.add_argument("--schemes", metavar="S1,S2", default=None,
                   help="stability only: the schemes to map (default: implex,implicit,newmark-0,newmark-0.3)")
    _add_set(p)

    _add_run_directory(sub, "report", "recompute a finished silo run's discharge results and figures from its files",
                       "Re-derive the stagnant fractions, flow pattern, bottom pressure rise and the marker, "
                       "trajectory, velocity-field and 3-D figures of a silo run directory from its markers.csv, "
                       "wall_pressure.csv and field snapshots; merges them into its summary.json. Serial.",
                       "a silo run directory (written by `run`)")

    sub.add_parser("cases", help="list the built-in cases")
    sub.add_parser("keys", help="print the case-file schema as a Markdown table")
    return parser


# --------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------
def cmd_cases(args: argparse.Namespace) -> int:
    from dolfinx_pfem.config import builtin_cases, load_case

    cases = builtin_cases()
    if not cases:
        print("no built-in cases")
        return 0
    width = max(len(n) for n in cases)
    for name in cases:
        accuracy = ""
        try:
            case = load_case(name)
            scene, desc, accuracy = case.scene, case.description, case.accuracy
        except ConfigError as exc:
            scene, desc = "?", f"(invalid: {exc})"
        print(f"{name:<{width}}  {scene:<6}  {desc}".rstrip())
        if accuracy:
            print(f"{'':<{width}}  {'':<6}  measured: {accuracy}")
    return 0


def cmd_keys(args: argparse.Namespace) -> int:
    from dolfinx_pfem.config import schema_markdown

    sys.stdout.write(schema_markdown())
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from dolfinx_pfem.api import load_case
    from dolfinx_pfem.config import case_to_toml

    case = load_case(args.case, args.overrides)
    print(f"{args.case}: ok ({case.scene}, {case.model})")
    if args.print_toml:
        sys.stdout.write(case_to_toml(case))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from dolfinx_pfem import api

    if args.refinement_ratio is not None and not args.error_bar:
        raise ConfigError(f"--refinement-ratio {args.refinement_ratio!r} without --error-bar: it sets the meshes "
                          "of the error bar")
    case = api.load_case(args.case, args.overrides)  # all validation before anything is created
    if args.error_bar:
        from dolfinx_pfem import error_bar

        ratio = error_bar.REFINEMENT_RATIO if args.refinement_ratio is None else args.refinement_ratio
        error_bar.coarse_settings(case, ratio)        # a bad ratio: exit 2 before MPI or DOLFINx
        summary = error_bar.run_with_error_bar(args.case, args.overrides, args.out, ratio)
    else:
        summary = api.run(case, args.out)
    if _env_rank() == 0:
        print(f"results: {api.run_directory(case, args.out)}/")
        for name, bar in (summary.get("error_bar") or {}).get("headlines", {}).items():
            if bar.get("error_bar") is not None:
                print(f"  {name} = {bar['value']:.4g} ± {bar['error_bar']:.2g} {bar['unit']} "
                      f"({bar['convergence']}, order {bar['order_used']:.2f}, F_s {bar['safety_factor']:g})")
        if isinstance(summary, dict) and summary.get("figures"):
            print(f"figures: {summary['figures']}")
    return 0


def cmd_resume(args: argparse.Namespace) -> int:
    from dolfinx_pfem import api

    summary = api.resume(args.rundir)
    if _env_rank() == 0:
        print(f"results: {args.rundir}/ (resumed at t = {summary['resumed_from_s'][-1]:.6g} s)")
        if summary.get("figures"):
            print(f"figures: {summary['figures']}")
    return 0


def _check_study_options(args: argparse.Namespace) -> None:
    """ConfigError for options of `study` that do not go together."""
    modes = [f"{option} {value}" if option == "--jobs" else f"{option} {str(value)!r}"
             for option, value in (("--jobs", args.jobs), ("--plan", args.plan), ("--collect", args.collect))
             if value is not None]
    if len(modes) > 1:
        raise ConfigError(f"{modes[0]} and {modes[1]}: choose one (--jobs runs the study, --plan writes its runs' "
                          "commands, --collect reads their results)")
    if args.plan is None and args.collect is None:
        return
    if args.out is not None:
        raise ConfigError(f"--out {str(args.out)!r} with {modes[0]}: that DIR is the study's directory")
    if args.reuse:
        raise ConfigError(f"--reuse with {modes[0]}: --reuse applies to a study that runs (with or without --jobs)")
    if args.collect is not None and (args.case or args.overrides or args.values):
        given = "--case" if args.case else "--set" if args.overrides else "--values"
        raise ConfigError(f"{given} with {modes[0]}: the study's case, --set and --values are those of its plan "
                          f"({str(args.collect / 'plan.json')!r})")


def _refuse_options(args: argparse.Namespace, options: tuple, why: str) -> None:
    """ConfigError naming the first of `options` given to a study that does not take it."""
    for option in options:
        value = getattr(args, option.removeprefix("--"))
        if value not in (None, False):
            raise ConfigError(f"{option} with study {args.name}: {why}")


def cmd_stability(args: argparse.Namespace) -> int:
    """`study stability`: the map of `dolfinx_pfem.stability`, its runs as processes of their own."""
    from dolfinx_pfem import stability
    from dolfinx_pfem.studies import parse_values

    _refuse_options(args, ("--case", "--plan", "--collect", "--reuse"), "its problems are built in and it runs its "
                    "own processes (choose with --problems, --schemes, --values)")
    pick = (lambda text, default: tuple(t.strip() for t in text.split(",") if t.strip()) if text else default)
    result = stability.run_map(args.out, pick(args.problems, tuple(stability.PROBLEMS)),
                               pick(args.schemes, tuple(stability.SCHEMES)),
                               parse_values(args.values) or stability.TIME_STEPS, jobs=args.jobs or 1,
                               extra=args.overrides, echo=True)
    print(f"results: {result['outdir']}/")
    print(f"table: {result['table']}")
    print(f"figures: {result['figures']}")
    return 0


def cmd_accuracy(args: argparse.Namespace) -> int:
    """`study accuracy-*`: error against cost over the scene's knobs (`dolfinx_pfem.accuracy`)."""
    from dolfinx_pfem import accuracy

    _refuse_options(args, ("--values", "--plan", "--collect", "--reuse", "--problems", "--schemes"),
                    "its runs are the knobs of its scene (choose the base with --case and --set)")
    result = accuracy.run_accuracy(args.name, args.case, args.out, args.overrides, jobs=args.jobs or 1)
    print(f"results: {result['outdir']}/")
    print(f"table: {result['table']}")
    print(f"figures: {result['figures']}")
    if result["failed"]:
        raise SimulationError(f"study {args.name}: runs failed: {', '.join(result['failed'])} (see {result['table']})")
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    from dolfinx_pfem import study_runs
    from dolfinx_pfem.accuracy import ACCURACY_STUDIES
    from dolfinx_pfem.studies import parse_values, plan, run_study

    if args.name == "stability":
        return cmd_stability(args)
    if args.name in ACCURACY_STUDIES:
        return cmd_accuracy(args)
    if args.problems is not None or args.schemes is not None:
        raise ConfigError(f"--{'problems' if args.problems is not None else 'schemes'} with study {args.name}: "
                          "it belongs to study stability")
    _check_study_options(args)
    if args.collect is not None:
        result = study_runs.collect(args.name, args.collect)
    else:
        values = parse_values(args.values)
        plan(args.name, args.case, args.overrides, values)  # all validation before MPI, DOLFINx or any output
        if args.plan is not None:
            planned = study_runs.write_plan(args.name, args.plan, args.case, args.overrides, values)
            print(f"plan: {planned['commands']} ({planned['runs']} runs; run them, e.g. with "
                  f"`xargs -P 2 -d '\\n' -n 1 sh -c < {planned['commands']}`, then `dolfinx-pfem study "
                  f"{args.name} --collect {args.plan}`)")
            return 0
        try:
            if args.jobs is None or args.jobs == 1:
                result = run_study(args.name, args.case, args.out, args.overrides, values, echo=_env_rank() == 0,
                                   reuse=args.reuse)
            else:
                result = study_runs.run_jobs(args.name, args.case, args.out, args.overrides, values, args.jobs,
                                             reuse=args.reuse)
        except Interrupted as exc:
            raise Interrupted(f"{exc}; the same `dolfinx-pfem study` command with --reuse continues the study",
                              exc.signal) from None
    if _env_rank() == 0:
        print(f"results: {result['outdir']}/")
        print(f"table: {result['table']}")
        print(f"figures: {result['figures']}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from dolfinx_pfem.scenes.silo.report import rereport

    summary = rereport(args.rundir)
    print(f"{args.rundir}: {summary['flow_pattern']}; stagnant fraction per layer "
          + ", ".join(f"{f:.2f}" if f is not None else "nan" for f in summary["stagnant_fraction"]))
    print(f"figures: {summary['figures']}")
    return 0


def _parallel_world():
    """``MPI.COMM_WORLD`` if this is one rank of several (mpi4py already imported by a scene), else None."""
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is None or not mpi.Is_initialized() or mpi.Is_finalized() or mpi.COMM_WORLD.size == 1:
        return None
    return mpi.COMM_WORLD


def _abort_other_ranks(status: int) -> None:
    """In a parallel run, end every rank with ``status`` (``MPI_Abort``); a no-op in one process."""
    world = _parallel_world()
    if world is not None:
        sys.stdout.flush()
        sys.stderr.flush()
        world.Abort(status)


COMMANDS = {"run": cmd_run, "resume": cmd_resume, "study": cmd_study, "report": cmd_report, "check": cmd_check,
            "cases": cmd_cases, "keys": cmd_keys}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dolfinx-pfem`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ConfigError as exc:
        # Every rank validates the same input: under mpirun, say it once.
        if _env_rank() == 0:
            print(f"error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        _abort_other_ranks(1)
        return 1
    except Interrupted as exc:      # every rank stops after the same step
        if _env_rank() == 0:
            print(f"stopped: {exc}", file=sys.stderr)
        return 128 + exc.signal
    except KeyboardInterrupt:
        if _env_rank() == 0:
            print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `dolfinx-pfem keys | head`
        try:
            sys.stdout.close()
        except OSError:
            pass
        return 0
    except Exception:
        if _parallel_world() is not None:   # a bug: show it, then take the other ranks down with this one
            traceback.print_exc()
            _abort_other_ranks(1)
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
