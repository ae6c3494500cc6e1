"""The command line's checks before any work (issue 25): flags that would do nothing, values
whose cost grows without bound, outputs that would destroy an input.

Kept apart from :mod:`hsmmgmr.cli` so that the commands there read as what they do; like it,
this module imports only numpy at import time (``--help`` stays instant). Every message names
the flag and the fix.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "UsageError",
    "DEFAULT_PRESET",
    "DEFAULT_GAMMA",
    "MAX_DURATION_FACTOR",
    "message",
    "inputs_of",
    "check_emg_flags",
    "check_reference",
    "check_max_duration",
    "check_duration",
    "check_reproduce_outputs",
]

#: --preset and --gamma default to None (these are their values), so that giving them without
#: --stiffness-from-emg, where they do nothing, can be refused.
DEFAULT_PRESET = "button"
DEFAULT_GAMMA = 15.0
#: --duration may be at most this many times the longest demonstration: the skill describes
#: nothing after its end (the policy holds the last pose), and a bad value (1e9 s) would
#: otherwise allocate the whole reproduction before failing.
MAX_DURATION_FACTOR = 10.0
_EMG_FLAGS = ("k_min", "k_max", "preset", "gamma", "calibration_rest", "calibration_mvc")


class UsageError(Exception):
    """A command-line mistake found after parsing (reported on one line, exit status 2)."""


def message(exc: BaseException | str) -> str:
    """One line for a user error: the message alone (an OSError without its ``[Errno n]``)."""
    if isinstance(exc, str):
        return exc
    from hsmmgmr._atomic import WriteError

    if isinstance(exc, OSError) and not isinstance(exc, WriteError) and exc.strerror:
        msg = f"{exc.filename}: {exc.strerror}" if exc.filename else exc.strerror
    else:
        msg = str(exc).strip() or exc.__class__.__name__
        if isinstance(exc, KeyError):
            msg = f"missing {msg}"
    return msg.replace("\n", " ")


def inputs_of(args, paths: Sequence) -> list:
    """Every input file of a command: demonstrations, calibration recordings, URDF, model."""
    return [
        *paths,
        getattr(args, "calibration_rest", None),
        getattr(args, "calibration_mvc", None),
        getattr(args, "urdf", None),
        getattr(args, "model", None),
    ]


def check_emg_flags(args) -> None:
    """Refuse the EMG mapping's flags without ``--stiffness-from-emg``: silently ignored they
    would let the user believe the model was trained with them."""
    if getattr(args, "stiffness_from_emg", True):  # given, or a command without the switch
        return
    for name in _EMG_FLAGS:
        if getattr(args, name, None) is not None:
            flag = "--" + name.replace("_", "-")
            raise UsageError(
                f"{flag} only applies with --stiffness-from-emg (without it the stiffness is "
                f"read from the k1..kn columns); add --stiffness-from-emg or drop {flag}"
            )


def check_reference(args, demos, robot) -> None:
    """``--reference equilibrium`` needs the robot model and force columns: say which flag
    (the Python API's own message says ``robot=``)."""
    if args.reference != "equilibrium":
        return
    if robot is None:
        raise UsageError(
            f"--reference equilibrium needs the robot model: the demonstrations have "
            f"{demos[0].n_joints} joints and the built-in Panda has 7; give --urdf FILE "
            "--ee-frame NAME of your arm, or use --reference measured"
        )
    missing = [d.path for d in demos if d.force is None]
    if missing:
        raise ValueError(
            f"{missing[0]}: no force columns fx, fy, fz; --reference equilibrium needs them in "
            "every demonstration (or use --reference measured)"
        )


def check_max_duration(args, demos) -> None:
    """``--max-duration`` beyond the longest demonstration (in its samples) describes nothing a
    state can do, and the HSMM's memory grows with it (1e8 exhausts any machine): refused."""
    if args.max_duration is None:
        return
    longest = max(int(round(d.duration / float(np.median(np.diff(d.time))))) + 1 for d in demos)
    if args.max_duration > longest:
        raise UsageError(
            f"--max-duration {args.max_duration} samples is longer than the longest "
            f"demonstration ({longest} samples): no state can last longer than a whole "
            f"demonstration; give at most {longest}"
        )


def check_duration(args, skill) -> None:
    """``--duration`` at most MAX_DURATION_FACTOR x the longest demonstration (the caller has
    refused values <= 0)."""
    if args.duration is None:
        return
    longest = float(np.max(skill.durations_))
    if not args.duration <= MAX_DURATION_FACTOR * longest:
        raise UsageError(
            f"--duration {args.duration:g} s is more than {MAX_DURATION_FACTOR:g} times the "
            f"longest demonstration ({longest:.3g} s), after which the skill only holds its last "
            f"pose; give at most {MAX_DURATION_FACTOR * longest:.4g} s"
        )


def check_reproduce_outputs(args) -> None:
    """``reproduce``'s --out and --video: neither may be the model or the start demo, nor
    each other, nor unwritable (before the model is loaded)."""
    from hsmmgmr._atomic import check_output, same_file

    check_output(args.out, "--out", [args.model, args.start_from])
    if args.video is not None:
        check_output(args.video, "--video", [args.model, args.start_from])
        if same_file(args.video, args.out):
            raise UsageError("--video and --out name the same file; give two paths")
