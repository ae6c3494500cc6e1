"""The sub-commands of the ``hsmmgmr`` command line (:mod:`hsmmgmr.cli`): what ``fit``,
``stiffness``, ``check``, ``reproduce``, ``compare``, ``plot`` and ``import`` do once their
arguments are parsed, and the helpers they share.

Kept apart from the parser and the entry point in :mod:`hsmmgmr.cli`; like it, this module
imports only numpy at import time: the sub-commands import the toolkit inside their functions
(``--help`` stays instant).
"""

from __future__ import annotations

import sys

import numpy as np

from hsmmgmr._cli_checks import (
    DEFAULT_GAMMA,
    DEFAULT_PRESET,
    check_duration,
    check_max_duration,
    check_reference,
    check_reproduce_outputs,
    inputs_of,
    message,
)
from hsmmgmr._cli_checks import UsageError as _UsageError

PROG = "hsmmgmr"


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
