"""The ``hsmmgmr`` command line (also ``python -m hsmmgmr``).

Sub-commands::

    hsmmgmr fit DEMOS... --states K [--states-stiffness K2] [--stiffness-from-emg
                [--calibration-rest F --calibration-mvc F] (--preset P | --k-min .. --k-max ..)
                [--urdf FILE --ee-frame NAME]] [--allow-gaps] --out model.npz
    hsmmgmr stiffness DEMOS... [--calibration-rest F --calibration-mvc F] [robot flags]
                --out DIR
    hsmmgmr reproduce model.npz (--start q1,...,qn | --start-from DEMO.csv) --out traj.csv
                [--duration S] [--simulate button|box [--video out.gif]]
    hsmmgmr compare RESULTS.json...
    hsmmgmr plot model.npz DEMOS... --out DIR
    hsmmgmr check DEMOS... [--allow-gaps]
    hsmmgmr import SOURCE... --out DIR (ROS bags: --joints TOPIC [--wrench TOPIC] [--emg TOPIC];
                XDF: --joint-stream NAME [--emg-stream NAME] [--marker-stream NAME]) [--segment ..]

DEMOS may name files or folders (every ``*.csv`` in a folder, sorted). Without ``--urdf`` the
robot model is the built-in Panda (7 joints); demonstrations of another arm need
``--urdf FILE --ee-frame NAME`` for the sEMG stiffness mapping and the equilibrium reference.

A user error (a malformed CSV, a missing file, a bad argument) ends with exit status 1 (2 for
an unparsable command line) and one line on stderr naming the problem; never a traceback.
``--debug`` shows the traceback instead.

Nothing is lost: every command checks its outputs before any work (an output that is one of
its inputs, or that its folder cannot hold, is refused) and every file is replaced atomically
(:mod:`hsmmgmr._atomic`). ``fit`` refuses the recordings :func:`hsmmgmr.data.fit_problems`
finds (time in ms, gaps, spikes, ...) and ``check`` reports them with the same message.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence

from hsmmgmr._cli_checks import (
    DEFAULT_GAMMA,
    DEFAULT_PRESET,
    MAX_DURATION_FACTOR,
    UsageError,
    check_emg_flags,
)
from hsmmgmr._cli_commands import (
    PROG,
    _cmd_check,
    _cmd_compare,
    _cmd_fit,
    _cmd_import,
    _cmd_plot,
    _cmd_reproduce,
    _cmd_stiffness,
    _error,
    _warn,
)

__all__ = ["main", "build_parser"]


DEFAULT_N_ITER = 100  # = hsmmgmr.skill.DEFAULT_N_ITER (a test checks; not imported: fast --help)
REPRODUCTIONS = ("gmr", "lqt")  # = hsmmgmr.skill.REPRODUCTIONS (a test checks, as above)
# The sub-commands (hsmmgmr._cli_commands) import the toolkit (JAX, MuJoCo, Pinocchio: seconds)
# inside their functions, so that --help, --version and usage errors answer at once.


_UsageError = UsageError  # a command-line mistake found after parsing (exit status 2)


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (``prog: error: ... (see --help)``)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings of the toolkit (ConvergenceWarning, DataWarning) as one line each."""
    _warn(f"{message} [{category.__name__}]")


def _states(text: str) -> int | str:
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer or 'auto', got {text!r}") from None


# ------------------------------------------------------------------------------- the parser
def _add_robot_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("robot model (default: the built-in 7-joint Panda)")
    g.add_argument("--urdf", metavar="FILE", help="URDF of the arm the demos were recorded on")
    g.add_argument("--ee-frame", metavar="NAME", help="end-effector frame of --urdf")


def _add_emg_options(p: argparse.ArgumentParser, switch: bool = True) -> None:
    g = p.add_argument_group("stiffness from sEMG (instead of k1..kn columns)")
    if switch:
        g.add_argument(
            "--stiffness-from-emg",
            action="store_true",
            help="derive joint stiffness from the demos' raw biceps/triceps EMG columns",
        )
    g.add_argument(
        "--preset",
        choices=("button", "box"),
        help=f"stiffness limits of the paper's task (Panda; default: {DEFAULT_PRESET})",
    )
    g.add_argument(
        "--k-min", metavar="a,b,...", help="lowest joint stiffness, Nm/rad, one per joint"
    )
    g.add_argument(
        "--k-max", metavar="a,b,...", help="highest joint stiffness, Nm/rad, one per joint"
    )
    g.add_argument("--calibration-rest", metavar="F", help="rest EMG recording (CSV)")
    g.add_argument("--calibration-mvc", metavar="F", help="maximum voluntary contraction EMG (CSV)")
    g.add_argument(
        "--gamma",
        type=float,
        help=f"robot/human stiffness ratio (default {DEFAULT_GAMMA:g})",
    )
    _add_robot_options(p)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("hsmmgmr")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "unknown"


def _common(sub, name: str, **kwargs) -> argparse.ArgumentParser:
    """A sub-command parser that also accepts ``--debug`` after the sub-command."""
    p = sub.add_parser(name, **kwargs)
    p.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks"
    )
    p.add_argument(
        "--no-compile-cache",
        action="store_true",
        default=argparse.SUPPRESS,
        help="do not use JAX's persistent compilation cache (see hsmmgmr --help)",
    )
    return p


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of the ``hsmmgmr`` command."""
    ap = _Parser(
        prog=PROG,
        description="Variable-impedance skills from demonstrations: train the two HSMMs of the "
        "method on CSV demonstrations, reproduce, compare study results, plot.",
    )
    ap.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    ap.add_argument(
        "--no-compile-cache",
        action="store_true",
        help="do not use JAX's persistent compilation cache (default: on, in "
        "$XDG_CACHE_HOME/hsmmgmr/jax, i.e. ~/.cache/hsmmgmr/jax: a second run loads the "
        "compiled HSMM programs instead of compiling them; HSMMGMR_COMPILE_CACHE=0 turns it "
        "off, HSMMGMR_COMPILE_CACHE=DIR moves it)",
    )
    ap.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    demos_help = "demonstration CSV files or folders (all *.csv in a folder)"

    p = _common(sub, "fit", help="train the motion and stiffness HSMMs on CSV demonstrations")
    p.add_argument("demos", nargs="+", metavar="DEMO.csv", help=demos_help)
    p.add_argument(
        "--states",
        type=_states,
        required=True,
        metavar="K",
        help="states of the motion model, or 'auto': chosen by BIC among 4..20 (see --select)",
    )
    p.add_argument(
        "--states-stiffness",
        type=_states,
        metavar="K2",
        help="states of the stiffness model (default K), or 'auto'",
    )
    p.add_argument(
        "--select",
        choices=("bic", "heldout"),
        default="bic",
        help="criterion of 'auto': BIC, or leave-one-demo-out GMR error (slower)",
    )
    p.add_argument(
        "--max-duration", type=int, metavar="D", help="d_max in samples (default 2.5 T/K)"
    )
    p.add_argument(
        "--iter",
        type=int,
        default=DEFAULT_N_ITER,
        help=f"maximum EM iterations per model (default {DEFAULT_N_ITER}, as the studies)",
    )
    p.add_argument(
        "--seed",
        type=int,
        help="stored with the model; has no effect on training: the HSMMs are initialised "
        "deterministically (equal time bins per demonstration), so the same demonstrations "
        "always give the same model (a warning says so when it is given)",
    )
    p.add_argument(
        "--allow-gaps",
        action="store_true",
        help="train on demonstrations with time gaps (a step longer than 10 times the median "
        "sample step, refused by default as a dropout: the models interpolate across it)",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="model.npz",
        help="output model file (checked before training; replaced atomically: a failed save "
        "keeps the previous file)",
    )
    p.add_argument(
        "--reproduction",
        choices=REPRODUCTIONS,
        default="gmr",
        help="the skill's default reproduction, saved with it: 'gmr' = the paper's eq. 20 "
        "(GMR velocity integrated), 'lqt' = the predicted state sequence tracked by a "
        "receding-horizon LQT (docs/models.md); default gmr",
    )
    p.add_argument(
        "--reference",
        choices=("auto", "measured", "equilibrium"),
        default="auto",
        help="what the velocity model learns: 'equilibrium' = the command reconstructed from "
        "q, dq, k and the force columns with the Panda's model (contact tasks), 'measured' = "
        "the measured angles; 'auto' (default): equilibrium for Panda demos with force columns "
        "(metadata robot=panda or from the simulated teacher), else measured",
    )
    _add_emg_options(p)
    p.set_defaults(func=_cmd_fit)

    p = _common(
        sub,
        "stiffness",
        help="joint stiffness from the demos' sEMG, written as k1..kn columns for inspection",
    )
    p.add_argument("demos", nargs="+", metavar="DEMO.csv", help=demos_help)
    p.add_argument("--out", required=True, metavar="DIR", help="folder: DIR/<file name> per demo")
    _add_emg_options(p, switch=False)
    p.set_defaults(func=_cmd_stiffness)

    p = _common(
        sub,
        "check",
        help="validate demonstrations, print what they hold and what fit would refuse "
        "(exit status 1 if it would refuse any)",
    )
    p.add_argument("demos", nargs="+", metavar="DEMO.csv", help=demos_help)
    p.add_argument(
        "--allow-gaps", action="store_true", help="as fit --allow-gaps: do not report time gaps"
    )
    p.set_defaults(func=_cmd_check)

    p = _common(sub, "reproduce", help="reproduce a trained skill from a start pose")
    p.add_argument("model", metavar="model.npz")
    p.add_argument("--start", metavar="q1,...,qn", help="start joint angles [rad]")
    p.add_argument("--start-from", metavar="DEMO.csv", help="start at the first pose of a demo")
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help=f"seconds (default: longest demo; at most {MAX_DURATION_FACTOR:g} times it)",
    )
    p.add_argument(
        "--simulate",
        choices=("button", "box"),
        help="run it on the simulated Panda in that scene instead of kinematically",
    )
    p.add_argument(
        "--video", metavar="out.gif", help="with --simulate: render the rollout (GIF or MP4)"
    )
    p.add_argument(
        "--reproduction",
        choices=REPRODUCTIONS,
        help="'gmr' (eq. 20) or 'lqt' (tracking of the predicted state sequence); default: "
        "the one the skill was fitted with",
    )
    p.add_argument("--out", required=True, metavar="traj.csv", help="output trajectory CSV")
    p.set_defaults(func=_cmd_reproduce)

    p = _common(sub, "compare", help="tables of success, SCC and RMSE across results.json files")
    p.add_argument("results", nargs="+", metavar="results.json")
    p.set_defaults(func=_cmd_compare)

    p = _common(sub, "plot", help="learned stiffness vs angle and vs time with the demos")
    p.add_argument("model", metavar="model.npz")
    p.add_argument("demos", nargs="+", metavar="DEMO.csv", help=demos_help)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder for PNG figures")
    p.add_argument("--joints", metavar="j1,j2", help="1-based joints to plot (default all)")
    _add_emg_options(p)
    p.set_defaults(func=_cmd_plot)

    p = _common(
        sub,
        "import",
        help="demonstration CSVs from ROS bags (ROS 1, ROS 2 MCAP/sqlite3) and XDF sessions",
    )
    p.add_argument(
        "sources",
        nargs="+",
        metavar="SOURCE",
        help="ROS 1 .bag, ROS 2 bag folder (or its .mcap/.db3), or .xdf (Lab Streaming Layer)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder: one CSV per demo")
    g = p.add_argument_group("ROS bags")
    g.add_argument(
        "--joints", metavar="TOPIC", help="sensor_msgs/JointState topic (required for bags)"
    )
    g.add_argument("--wrench", metavar="TOPIC", help="geometry_msgs/WrenchStamped topic: fx,fy,fz")
    g.add_argument("--emg", metavar="TOPIC", help="raw sEMG, a numeric array message per sample")
    g.add_argument(
        "--stamps",
        choices=("header", "log"),
        default="header",
        help="place messages at header.stamp (default) or at the bag's receive time",
    )
    g = p.add_argument_group("XDF (Lab Streaming Layer)")
    g.add_argument("--joint-stream", metavar="NAME", help="joint-angle stream (required for XDF)")
    g.add_argument("--emg-stream", metavar="NAME", help="raw sEMG stream")
    g.add_argument("--force-stream", metavar="NAME", help="force stream (fx, fy, fz)")
    g.add_argument("--marker-stream", metavar="NAME", help="markers that cut demonstrations")
    g = p.add_argument_group("both")
    g.add_argument(
        "--joint-names", metavar="a,b,...", help="joints to read, in column order (q1..qn)"
    )
    g.add_argument("--urdf", metavar="FILE", help="the joints must be joints of this URDF")
    g.add_argument(
        "--emg-channels",
        metavar="a,b=name,...",
        help="sEMG channels to keep (src=name renames), or their names when unnamed",
    )
    g.add_argument(
        "--emg-offset",
        type=float,
        default=0.0,
        metavar="S",
        help="seconds added to the sEMG stamps to put them on the joints' clock (default 0)",
    )
    g.add_argument(
        "--segment",
        metavar="TOPIC|START:STOP,...",
        help="cut into demonstrations: a Bool/Empty marker topic, or seconds from the start",
    )
    g.add_argument(
        "--max-gap",
        type=float,
        default=2.5,
        metavar="F",
        help="longest interval inside a demo, in median sample intervals (default 2.5)",
    )
    p.set_defaults(func=_cmd_import)
    return ap


def _check_counts(args) -> None:
    for name in ("states", "states_stiffness", "max_duration", "iter"):
        v = getattr(args, name, None)
        if v is not None and v != "auto" and v < 1:
            raise _UsageError(f"--{name.replace('_', '-')} must be >= 1, got {v}")
    if getattr(args, "stiffness_from_emg", False) or args.command == "stiffness":
        if (args.calibration_rest is None) != (args.calibration_mvc is None):
            raise _UsageError("give both --calibration-rest and --calibration-mvc, or neither")
    check_emg_flags(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hsmmgmr``; returns the exit status."""
    parser = build_parser()
    raw = list(sys.argv[1:] if argv is None else argv)
    # "--start -0.1,0.2,..." would be read as an option: glue a negative number list on.
    argv, i = [], 0
    while i < len(raw):
        a = raw[i]
        nxt = raw[i + 1] if i + 1 < len(raw) else ""
        if a in ("--start", "--joints", "--k-min", "--k-max") and len(nxt) > 1 and nxt[0] == "-":
            if nxt[1].isdigit() or nxt[1] == ".":
                argv.append(f"{a}={nxt}")
                i += 2
                continue
        argv.append(a)
        i += 1
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    if not args.no_compile_cache:
        # the warm start: a global JAX setting, so the entry point sets it, never the library
        from hsmmgmr import _compile_cache

        _compile_cache.enable()
    try:
        _check_counts(args)
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = _show_warning
            return int(args.func(args))
    except _UsageError as exc:
        if args.debug:
            raise
        print(
            f"{PROG} {args.command}: error: {exc} (see {PROG} {args.command} --help)",
            file=sys.stderr,
        )
        return 2
    except (ValueError, OSError, KeyError) as exc:
        # CSVFormatError is a ValueError whose message names file, row and column; an OSError
        # (a WriteError of an output, a disk full) is one line too, without a traceback.
        if args.debug:
            raise
        _error(args, exc)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
