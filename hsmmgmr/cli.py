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

import numpy as np

from hsmmgmr._cli_checks import (
    DEFAULT_GAMMA,
    DEFAULT_PRESET,
    MAX_DURATION_FACTOR,
    UsageError,
    check_duration,
    check_emg_flags,
    check_max_duration,
    check_reference,
    check_reproduce_outputs,
    inputs_of,
    message,
)

__all__ = ["main", "build_parser"]


PROG = "hsmmgmr"
DEFAULT_N_ITER = 100  # = hsmmgmr.skill.DEFAULT_N_ITER (a test checks; not imported: fast --help)
REPRODUCTIONS = ("gmr", "lqt")  # = hsmmgmr.skill.REPRODUCTIONS (a test checks, as above)
# The sub-commands import the toolkit (JAX, MuJoCo, Pinocchio: seconds) inside their functions,
# so that --help, --version and usage errors answer at once.


_UsageError = UsageError  # a command-line mistake found after parsing (exit status 2)


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (``prog: error: ... (see --help)``)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _floats(text: str, name: str) -> np.ndarray:
    try:
        v = np.array([float(s) for s in text.replace(" ", "").split(",") if s != ""])
    except ValueError:
        raise _UsageError(f"{name} must be comma-separated numbers, got {text!r}") from None
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise _UsageError(f"{name} must be finite comma-separated numbers, got {text!r}")
    return v


def _warn(msg: str) -> None:
    print(f"{PROG}: warning: {msg}", file=sys.stderr)


def _error(args, exc: BaseException | str) -> None:
    print(f"{PROG} {args.command}: error: {message(exc)}", file=sys.stderr)


def _stderr_is_terminal() -> bool:
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):
        return False


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings of the toolkit (ConvergenceWarning, DataWarning) as one line each."""
    _warn(f"{message} [{category.__name__}]")


def _robot(args, n_joints: int):
    """The robot model of the command line: ``--urdf``, else the built-in Panda for 7-joint
    demonstrations, else None (no model: kinematic use only)."""
    from hsmmgmr.robots.model import RobotModel, panda_model

    urdf = getattr(args, "urdf", None)
    if urdf is not None:
        if not args.ee_frame:
            raise _UsageError("--urdf needs --ee-frame NAME (the end-effector frame)")
        robot = RobotModel.from_urdf(urdf, args.ee_frame)
        if robot.n_joints != n_joints:
            raise ValueError(
                f"{urdf}: the URDF has {robot.n_joints} joints, the demonstrations {n_joints}"
            )
        return robot
    if getattr(args, "ee_frame", None):
        raise _UsageError("--ee-frame needs --urdf FILE")
    return panda_model() if n_joints == 7 else None


def _limits(args):
    from hsmmgmr.demo_stiffness import stiffness_limits

    k_min = None if args.k_min is None else _floats(args.k_min, "--k-min")
    k_max = None if args.k_max is None else _floats(args.k_max, "--k-max")
    if (k_min is None) != (k_max is None):
        raise _UsageError("give both --k-min and --k-max, or neither")
    if k_min is not None and k_min.size != k_max.size:
        raise _UsageError(f"--k-min has {k_min.size} values, --k-max {k_max.size}")
    for flag, v in (("--k-min", k_min), ("--k-max", k_max)):
        if v is not None and np.any(v <= 0):
            raise _UsageError(
                f"{flag} must be > 0 Nm/rad for every joint, got {','.join(f'{x:g}' for x in v)}"
            )
    return stiffness_limits(args.preset or DEFAULT_PRESET, k_min, k_max)


def _gamma(args) -> float:
    return DEFAULT_GAMMA if args.gamma is None else float(args.gamma)


def _states(text: str) -> int | str:
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer or 'auto', got {text!r}") from None


def _read_demos(paths):
    from hsmmgmr.data import expand_demo_paths, read_demos

    return read_demos([str(p) for p in expand_demo_paths(paths)])


# ------------------------------------------------------------------------------- sub-commands
def _demo_stiffness(demos, args, robot, force: bool = False):
    """(stiffness per demo, calibration) from EMG if asked, else None (the demos' k are used)."""
    if not (force or getattr(args, "stiffness_from_emg", False)):
        return None
    from hsmmgmr.demo_stiffness import stiffness_from_emg

    return stiffness_from_emg(
        demos,
        preset=_limits(args),
        calibration_rest=args.calibration_rest,
        calibration_mvc=args.calibration_mvc,
        gamma=_gamma(args),
        return_calibration=True,
        robot=robot,
    )


def _cmd_fit(args) -> int:
    from hsmmgmr._atomic import check_output
    from hsmmgmr.data import expand_demo_paths, read_demos_for_fit
    from hsmmgmr.skill import Skill

    paths = expand_demo_paths(args.demos)
    # before any work: an output that is an input, or that cannot be written, is refused now
    # rather than after minutes of training
    check_output(args.out, "--out", inputs_of(args, paths))
    demos = read_demos_for_fit([str(p) for p in paths], allow_gaps=args.allow_gaps)
    robot = _robot(args, demos[0].n_joints)
    check_reference(args, demos, robot)
    check_max_duration(args, demos)
    if args.seed is not None:
        _warn(
            "--seed has no effect: the HSMMs are initialised deterministically (equal time "
            "bins per demonstration) and no later step is random; drop --seed"
        )
    print(
        f"read {len(demos)} demonstrations ({demos[0].n_joints} joints); robot model: "
        f"{'none (kinematic)' if robot is None else robot.source}"
    )
    ks_cal = _demo_stiffness(demos, args, robot)
    ks, cal = ks_cal if ks_cal is not None else (None, None)
    if ks is not None:
        lim = (
            "--k-min/--k-max"
            if args.k_min is not None
            else f"preset {args.preset or DEFAULT_PRESET!r}"
        )
        print(f"stiffness from EMG with the limits of {lim}, gamma={_gamma(args):g}")
    k2 = args.states if args.states_stiffness is None else args.states_stiffness
    skill = Skill(
        n_states_motion=args.states,
        n_states_stiffness=k2,
        selection=args.select,
        max_duration=args.max_duration,
        n_iter=args.iter,
        seed=0 if args.seed is None else args.seed,
        verbose=_stderr_is_terminal(),  # a tqdm bar per model; else one line per model
        reproduction=args.reproduction,
    )
    skill.fit(
        demos,
        stiffness=ks,
        progress=print,
        reference=args.reference,
        calibration=cal,
        robot=robot,
    )
    path = skill.save(args.out)
    print(
        f"final log-likelihood: motion {skill.log_likelihood_motion_:.6g}, "
        f"stiffness {skill.log_likelihood_stiffness_:.6g}"
    )
    print(f"wrote {path}")
    return 0


def _cmd_stiffness(args) -> int:
    from hsmmgmr._atomic import check_output
    from hsmmgmr.data import expand_demo_paths
    from hsmmgmr.demo_stiffness import add_stiffness_columns

    paths = expand_demo_paths(args.demos)
    check_output(
        args.out, "--out", inputs_of(args, paths), kind="dir", files=[p.name for p in paths]
    )
    demos = _read_demos(paths)
    robot = _robot(args, demos[0].n_joints)
    ks, _ = _demo_stiffness(demos, args, robot, force=True)
    paths = add_stiffness_columns(demos, ks, args.out)
    for d, k, p in zip(demos, ks, paths, strict=True):
        lo, hi = np.min(k, axis=0), np.max(k, axis=0)
        rng = ", ".join(
            f"k{j + 1} {a:.3g}..{b:.3g}" for j, (a, b) in enumerate(zip(lo, hi, strict=True))
        )
        print(f"{d.path}: {rng} Nm/rad -> {p}")
    return 0


def _cmd_check(args) -> int:
    from hsmmgmr.data import describe_demo, expand_demo_paths

    # Every file is checked, each error is reported with the message fit would give, and the
    # status is 1 if fit would refuse any of them.
    refused = 0
    for p in expand_demo_paths(args.demos):
        try:
            info = describe_demo(p, allow_gaps=args.allow_gaps)
        except (ValueError, OSError) as exc:
            if args.debug:
                raise
            refused += 1
            _error(args, exc)
            continue
        emg = info.get("emg_channels") or []
        rate = info.get("rate_hz")
        emg_txt = "none"
        if emg:
            er = info.get("emg_rate_hz")
            emg_txt = f"{', '.join(emg)} ({info.get('emg_kind')}"
            emg_txt += f", {er:.4g} Hz)" if er else ")"
        print(
            f"{p}: {info['joints']} joints, {info['samples']} samples over "
            f"{info['duration_s']:.4g} s"
            + (f" ({rate:.4g} Hz)" if rate else "")
            + f"; columns {', '.join(info['columns'])}; sEMG: {emg_txt}"
        )
        for w in info.get("warnings", []):
            _warn(w)
        for msg in info.get("refusals", []):
            _error(args, msg)
        refused += bool(info.get("refusals"))
    if refused:
        print(f"{refused} file(s) would be refused by {PROG} fit", file=sys.stderr)
    return 1 if refused else 0


def _cmd_reproduce(args) -> int:
    from pathlib import Path

    from hsmmgmr.data import Demonstration, read_demo, write_demo
    from hsmmgmr.policies import make_policy, reproduce_kinematic
    from hsmmgmr.skill import Skill

    check_reproduce_outputs(args)  # before any work: no output may be an input
    skill = Skill.load(args.model)
    if (args.start is None) == (args.start_from is None):
        raise _UsageError("give exactly one of --start q1,...,qn and --start-from DEMO.csv")
    if args.start is not None:
        q0 = _floats(args.start, "--start")
    else:
        q0 = read_demo(args.start_from).q[0]
    if q0.size != skill.n_joints_:
        raise _UsageError(
            f"the start pose has {q0.size} joint angles, the model has {skill.n_joints_} joints"
        )
    if args.duration is not None and not args.duration > 0:
        raise _UsageError(f"--duration must be > 0 s, got {args.duration}")
    check_duration(args, skill)  # at most MAX_DURATION_FACTOR x the longest demonstration
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)  # as fit does for its --out
    if args.video is not None and args.simulate is None:
        raise _UsageError("--video needs --simulate button|box")
    dist, limit = skill.start_distance(q0), skill.start_distance_limit()
    outside = dist > limit
    if outside:
        _warn(
            f"the start pose lies outside the demonstrated range: Mahalanobis distance "
            f"{dist:.3g} to the nearest state of the motion model (99.9 % of a state's own "
            f"samples lie within {limit:.3g}); the demonstrations start near "
            f"{','.join(f'{v:.3g}' for v in skill.q_start_)} rad"
        )
    policy = make_policy(
        "3",
        skill,
        # as in the studies: hold the reference from 1.25 x the longest demonstration on
        horizon=None if args.simulate is None else 1.25 * float(np.max(skill.durations_)),
        reproduction=args.reproduction,
    )
    if args.simulate is None:
        r = reproduce_kinematic(skill, q0, duration=args.duration, policy=policy)
        demo = Demonstration(time=r["time"], q=r["q"], dq=r["dq"], k=r["k"])
        write_demo(args.out, demo)
        acted = {k: v for k, v in r["guards"].items() if v}
        print(
            f"reproduced {r['time'][-1]:.2f} s ({r['time'].size} samples, kinematic, perfect "
            f"tracking); wrote {args.out}"
        )
        _print_guards(acted, outside)
        return 0
    from hsmmgmr.robots.rollout import rollout
    from hsmmgmr.robots.scenes import BoxTask, ButtonTask

    if skill.n_joints_ != 7:
        raise _UsageError(
            f"--simulate needs a 7-joint (Panda) model, this one has {skill.n_joints_}"
        )
    task = ButtonTask() if args.simulate == "button" else BoxTask()
    duration = args.duration if args.duration is not None else float(task.duration)
    log = rollout(task, policy, duration=duration, q0=q0)
    demo = Demonstration(
        time=np.asarray(log.time),
        q=np.asarray(log.q),
        dq=np.asarray(log.dq),
        k=np.asarray(log.k),
        force=np.asarray(log.contact_force),
    )
    write_demo(args.out, demo)
    print(
        f"simulated {args.simulate} for {duration:.2f} s: task "
        f"{'SUCCEEDED' if log.success else 'FAILED'}, peak contact force "
        f"{float(np.max(log.force_norm)):.2f} N; wrote {args.out}"
    )
    acted = {k: v for k, v in policy.guards().items() if v}
    _print_guards(acted, outside)
    if args.video is not None:
        from hsmmgmr.robots.render import render_rollout

        try:
            path = render_rollout(task, log, args.video)
        except RuntimeError as exc:  # no OpenGL backend for MuJoCo's offscreen renderer
            _warn(f"video skipped: {exc}")
        else:
            print(f"wrote {path}")
    return 0


def _print_guards(acted: dict, outside: bool) -> None:
    """Say whether the reference was limited (and by which bound) or extrapolated."""
    counts = ", ".join(f"{k} {v}" for k, v in acted.items()) if acted else "none"
    print(f"bounds that acted (ticks): {counts}")
    if acted:
        print("the reference was LIMITED by the bounds above; it is not the learned skill's")
    if outside:
        print(
            "the start lies outside the demonstrations: the reproduction EXTRAPOLATES the model "
            "and is not a reproduction of the demonstrated skill"
        )


def _cmd_compare(args) -> int:
    from hsmmgmr.results import compare_table

    print(compare_table(args.results))
    return 0


def _cmd_plot(args) -> int:
    from hsmmgmr._atomic import check_output
    from hsmmgmr.data import expand_demo_paths, read_demos_for_fit
    from hsmmgmr.plotting import FIGURES
    from hsmmgmr.skill import Skill

    paths = expand_demo_paths(args.demos)
    check_output(args.out, "--out", inputs_of(args, paths), kind="dir", files=FIGURES)
    skill = Skill.load(args.model)
    # the demonstrations a skill is plotted with are what fit accepts (a single row, time in
    # ms, ... are named as fit names them); gaps are drawn as they are
    demos = read_demos_for_fit([str(p) for p in paths], allow_gaps=True)
    if demos[0].n_joints != skill.n_joints_:
        raise _UsageError(
            f"the demonstrations have {demos[0].n_joints} joints, the model {skill.n_joints_}"
        )
    ks_cal = _demo_stiffness(demos, args, _robot(args, demos[0].n_joints))
    ks = ks_cal[0] if ks_cal is not None else None
    if ks is None:
        missing = [d.path for d in demos if d.k is None]
        if missing:
            raise ValueError(
                f"{missing[0]}: has no stiffness columns k1..kn; use --stiffness-from-emg"
            )
        ks = [d.k for d in demos]
    joints = None
    if args.joints:
        joints = [int(j) - 1 for j in _floats(args.joints, "--joints")]
    from hsmmgmr.plotting import plot_skill

    paths = plot_skill(
        skill, [d.time for d in demos], [d.q for d in demos], ks, args.out, joints=joints
    )
    for p in paths:
        print(f"wrote {p}")
    return 0


def _cmd_import(args) -> int:
    """``hsmmgmr import``: one CSV per demonstration of each ROS bag / XDF recording."""
    from pathlib import Path

    from hsmmgmr.data import read_demo
    from hsmmgmr.io import (
        MissingExtraError,
        demo_file_names,
        parse_segment,
        read_bag,
        read_xdf,
        source_kind,
        write_demos,
    )

    segment = None if args.segment is None else parse_segment(args.segment)
    kinds, stems = [], {}
    for src in args.sources:
        kind = source_kind(src)
        if kind is None:
            if not Path(src).exists():
                raise FileNotFoundError(f"no such file: {src}")
            raise _UsageError(f"{src}: not a ROS bag (.bag, ROS 2 folder, .mcap, .db3) or .xdf")
        if kind == "bag" and args.joints is None:
            raise _UsageError(f"{src} is a ROS bag: give its JointState topic with --joints TOPIC")
        if kind == "xdf" and args.joint_stream is None:
            raise _UsageError(f"{src} is an XDF file: give its joint stream, --joint-stream NAME")
        if kind == "xdf" and isinstance(segment, str):
            raise _UsageError("an XDF session is cut by --marker-stream NAME or --segment A:B,..")
        if kind == "xdf" and args.marker_stream is not None and segment is not None:
            raise _UsageError("give --marker-stream or --segment START:STOP, not both")
        stem = demo_file_names(src, 1, False)[0]
        if stem in stems:
            raise _UsageError(f"{stems[stem]} and {src} would both write {stem}; import them apart")
        stems[stem] = src
        kinds.append(kind)
    common = dict(
        joint_names=args.joint_names,
        urdf=args.urdf,
        emg_channels=args.emg_channels,
        emg_offset=args.emg_offset,
        max_gap=args.max_gap,
    )
    failed = 0
    for src, kind in zip(args.sources, kinds, strict=True):
        try:
            if kind == "bag":
                demos = read_bag(
                    src,
                    args.joints,
                    wrench=args.wrench,
                    emg=args.emg,
                    segment=segment,
                    stamps=args.stamps,
                    **common,
                )
            else:
                demos = read_xdf(
                    src,
                    args.joint_stream,
                    emg_stream=args.emg_stream,
                    force_stream=args.force_stream,
                    marker_stream=args.marker_stream,
                    segment=segment,
                    **common,
                )
        except MissingExtraError as exc:
            print(f"{PROG} import: error: {exc}", file=sys.stderr)
            return 1
        except (ValueError, FileNotFoundError) as exc:  # RecordingError: file, topic and time
            if args.debug:
                raise
            print(f"{PROG} import: error: {' '.join(str(exc).split())}", file=sys.stderr)
            failed += 1
            continue
        cut = args.segment is not None or (kind == "xdf" and args.marker_stream is not None)
        names = demo_file_names(src, len(demos), cut)
        for d, path in zip(demos, write_demos(demos, args.out, names), strict=True):
            read_demo(path)  # what check / fit will read: the same validation, now
            extras = ["force" if d.force is not None else "", "dq" if d.dq is not None else ""]
            emg = (
                f"sEMG {', '.join(d.emg_columns)} ({d.emg_time.size} samples, "
                f"{d.metadata.get('fs_emg')} Hz)"
                if d.has_emg
                else "no sEMG"
            )
            print(
                f"{src} [{d.metadata['segment']}] -> {path}: {d.n_joints} joints "
                f"({d.metadata.get('joint_names')}), {d.n_samples} samples over "
                f"{d.duration:.4g} s ({d.metadata.get('fs_joint')} Hz)"
                + "".join(f", {e}" for e in extras if e)
                + f"; {emg}"
            )
    return 1 if failed else 0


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
