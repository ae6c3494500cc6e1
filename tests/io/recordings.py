"""Recordings for the importer's tests, written with rosbags' own writers (ROS 1 ``.bag``,
ROS 2 MCAP and sqlite3) and with the XDF writer of ``xdf_writer.py``, from known signals.

The session: a 2-joint arm (the joints of tests/data/robots/planar_2link.urdf) publishing
``sensor_msgs/JointState`` at 100 Hz, a force sensor (``geometry_msgs/WrenchStamped``) at 500 Hz,
and a sEMG amplifier at 1 kHz whose clock runs ``EMG_OFFSET`` s behind the robot's; a marker
between two demonstrations. The recorded force carries a 180 Hz component that the 100 Hz joint
samples cannot represent: the importer's anti-aliasing filter must remove it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tests.io.xdf_writer import XDFStream, write_xdf

T0_NS = 1_700_000_000_000_000_000  # the robot's clock at the start of the session (ns)
JOINT_NAMES = ("shoulder", "elbow")
EMG_NAMES = ("biceps", "triceps")
EMG_OFFSET = 0.25  # s: amplifier clock + 0.25 s = robot clock
HF_HZ, HF_AMP = 180.0, 1.0  # the force's component above the joints' Nyquist frequency (N)
# receive latency of the recorder per topic (ns): log time = header stamp + latency
LATENCY = {"joints": 1_000_000, "wrench": 500_000, "emg": 300_000}
EMG_DEF = "std_msgs/Header header\nstring[] name\nfloat64[] data\n"
EMG_TYPE = "hsmm_test_msgs/msg/EMG"


def q_true(t: np.ndarray) -> np.ndarray:
    """(N, 2) joint angles, rad, at robot-clock seconds ``t`` from the session start."""
    return np.column_stack(
        [0.5 * np.sin(2 * np.pi * 0.5 * t), 0.4 + 0.3 * np.cos(2 * np.pi * 0.3 * t)]
    )


def dq_true(t: np.ndarray) -> np.ndarray:
    return np.column_stack(
        [0.5 * np.pi * np.cos(np.pi * t), -0.3 * 0.6 * np.pi * np.sin(0.6 * np.pi * t)]
    )


def force_true(t: np.ndarray) -> np.ndarray:
    """(N, 3) the force's slow part, N: what the joint-rate CSV should hold."""
    return np.column_stack(
        [2.0 * np.sin(2 * np.pi * 0.4 * t), -1.0 + 0.5 * t, 5.0 + 3.0 * np.sin(2 * np.pi * 0.7 * t)]
    )


def force_recorded(t: np.ndarray) -> np.ndarray:
    return force_true(t) + HF_AMP * np.sin(2 * np.pi * HF_HZ * t)[:, None]


def emg_values(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(scale=[0.05, 0.03], size=(n, 2))


@dataclass
class Session:
    """What was written: stamps (ns, on each device's clock) and values per stream."""

    joint_ns: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    wrench_ns: np.ndarray
    emg_ns: np.ndarray  # header stamps, amplifier clock
    emg_log_ns: np.ndarray
    emg: np.ndarray
    marker_ns: list[int] = field(default_factory=list)
    start_ns: int = 0  # the bag's first receive time


def _grid(start_s: float, stop_s: float, period_ns: int) -> np.ndarray:
    a = T0_NS + int(round(start_s * 1e9))
    n = int(np.floor((stop_s - start_s) * 1e9 / period_ns)) + 1
    return a + period_ns * np.arange(n, dtype=np.int64)


def _rel(ns) -> np.ndarray:
    return (np.asarray(ns, dtype=np.int64) - T0_NS).astype(np.float64) * 1e-9


def _typestore(ros1: bool):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    ts.register(get_types_from_msg(EMG_DEF, EMG_TYPE))
    return ts


def write_bag(
    path: str | Path,
    kind: str,
    *,
    duration: float = 4.5,
    joint_start: float = 0.2,
    joint_stop: float | None = None,
    marker: str | None = "empty",
    marker_times: tuple[float, ...] = (2.25,),
    emg: str | None = "stamped",
    emg_label: str = "biceps,triceps",
    wrench: bool = True,
    wrench_type: str = "geometry_msgs/msg/WrenchStamped",
    joint_fault: tuple | None = None,
    extra_joint: bool = False,
) -> Session:
    """Write a session bag. ``kind``: ``"ros1"`` (``path`` a ``.bag``), ``"mcap"`` or
    ``"sqlite3"`` (``path`` the ROS 2 bag folder). ``joint_fault``: ``("swap", i)`` swaps the
    header stamps of joint messages i and i+1, ``("dup", i)`` repeats stamp i, ``("gap", a, b)``
    drops the joint messages between a and b seconds. ``emg``: ``"stamped"`` (a custom message
    with header and names), ``"multiarray"`` (std_msgs/Float64MultiArray, no header) or None."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    ros1 = kind == "ros1"
    ts = _typestore(ros1)
    T = ts.types
    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr

    def header(ns: int):
        kw = {"seq": 0} if ros1 else {}
        stamp = T["builtin_interfaces/msg/Time"](sec=int(ns // 10**9), nanosec=int(ns % 10**9))
        return T["std_msgs/msg/Header"](**kw, stamp=stamp, frame_id="base")

    jns = _grid(joint_start, duration - 0.2 if joint_stop is None else joint_stop, 10_000_000)
    if joint_fault is not None and joint_fault[0] == "gap":
        keep = (_rel(jns) <= joint_fault[1]) | (_rel(jns) >= joint_fault[2])
        jns = jns[keep]
    q, dq = q_true(_rel(jns)), dq_true(_rel(jns))
    jstamp = jns.copy()
    if joint_fault is not None and joint_fault[0] == "swap":
        i = joint_fault[1]
        jstamp[[i, i + 1]] = jstamp[[i + 1, i]]
    if joint_fault is not None and joint_fault[0] == "dup":
        jstamp[joint_fault[1] + 1] = jstamp[joint_fault[1]]
    wns = _grid(0.0, duration, 2_000_000)
    true_e = _grid(0.0, duration, 1_000_000)
    ens = true_e - int(round(EMG_OFFSET * 1e9))  # the amplifier's clock
    ev = emg_values(ens.size)
    msgs: list[tuple[int, str, object]] = []  # (log ns, topic, message)
    names = [*JOINT_NAMES, "gripper"] if extra_joint else list(JOINT_NAMES)
    for k in range(jns.size):
        pos = np.append(q[k], 0.01) if extra_joint else q[k]
        vel = np.append(dq[k], 0.0) if extra_joint else dq[k]
        m = T["sensor_msgs/msg/JointState"](
            header=header(int(jstamp[k])),
            name=names,
            position=np.asarray(pos, dtype=np.float64),
            velocity=np.asarray(vel, dtype=np.float64),
            effort=np.zeros(0),
        )
        msgs.append((int(jns[k]) + LATENCY["joints"], "/joint_states", m))
    if wrench:
        f = force_recorded(_rel(wns))
        V = T["geometry_msgs/msg/Vector3"]
        for k in range(wns.size):
            if wrench_type == "geometry_msgs/msg/WrenchStamped":
                m = T[wrench_type](
                    header=header(int(wns[k])),
                    wrench=T["geometry_msgs/msg/Wrench"](
                        force=V(x=f[k, 0], y=f[k, 1], z=f[k, 2]), torque=V(x=0.0, y=0.0, z=0.0)
                    ),
                )
            else:
                m = T["std_msgs/msg/String"](data=f"{f[k, 2]}")
            msgs.append((int(wns[k]) + LATENCY["wrench"], "/wrench", m))
    elog = true_e + LATENCY["emg"]
    if emg == "stamped":
        for k in range(ens.size):
            m = T[EMG_TYPE](header=header(int(ens[k])), name=list(EMG_NAMES), data=ev[k].copy())
            msgs.append((int(elog[k]), "/emg", m))
    elif emg == "multiarray":
        dim = T["std_msgs/msg/MultiArrayDimension"](label=emg_label, size=2, stride=2)
        layout = T["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
        for k in range(ens.size):
            m = T["std_msgs/msg/Float64MultiArray"](layout=layout, data=ev[k].copy())
            msgs.append((int(elog[k]), "/emg", m))
    marker_ns = [T0_NS + int(round(t * 1e9)) for t in marker_times]
    if marker is not None:
        for i, mns in enumerate(marker_ns):
            if marker == "empty":
                m = T["std_msgs/msg/Empty"]()
            else:  # bool: alternately True (start) and False (stop)
                m = T["std_msgs/msg/Bool"](data=i % 2 == 0)
            msgs.append((mns, "/demo_marker", m))
    msgs.sort(key=lambda x: x[0])
    types = {
        "/joint_states": "sensor_msgs/msg/JointState",
        "/wrench": wrench_type,
        "/emg": EMG_TYPE if emg == "stamped" else "std_msgs/msg/Float64MultiArray",
        "/demo_marker": "std_msgs/msg/Empty" if marker == "empty" else "std_msgs/msg/Bool",
    }
    used = {topic for _, topic, _ in msgs}
    path = Path(path)
    if ros1:
        writer = Writer1(path)
    else:
        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
    with writer:
        conns = {t: writer.add_connection(t, types[t], typestore=ts) for t in types if t in used}
        for log_ns, topic, m in msgs:
            writer.write(conns[topic], log_ns, ser(m, types[topic]))
    return Session(
        joint_ns=jstamp,
        q=q,
        dq=dq,
        wrench_ns=wns,
        emg_ns=ens,
        emg_log_ns=elog,
        emg=ev,
        marker_ns=marker_ns,
        start_ns=min(m[0] for m in msgs),
    )


# ------------------------------------------------------------------------------------ XDF
TR0 = 5000.0  # the recording computer's LSL clock at the session start, s
XDF_JOINT_OFFSET = 3.0  # robot PC clock + 3.0 s = recorder clock
XDF_EMG_OFFSET = -12.5  # amplifier clock - 12.5 s = recorder clock


@dataclass
class XDFSession:
    joint_t: np.ndarray  # recorder-clock stamps, s
    q: np.ndarray
    force_t: np.ndarray
    emg_t: np.ndarray
    emg: np.ndarray
    marker_t: np.ndarray
    markers: list[str]


def write_session_xdf(
    path: str | Path,
    *,
    duration: float = 4.5,
    markers: tuple[tuple[float, str], ...] = ((2.25, "next"),),
    labels: bool = True,
    joint_fault: tuple | None = None,
) -> XDFSession:
    """An XDF file of the same session: joints (100 Hz, robot PC clock), force (500 Hz, robot
    PC clock), sEMG (1 kHz, amplifier clock) and string markers (recorder clock); ClockOffset
    chunks every second give each device clock's known offset to the recorder."""
    # the joints start after and stop before the other streams (as in the bags): the force
    # filter has samples to settle in around them
    tj = TR0 + 0.2 + 0.01 * np.arange(int(round((duration - 0.4) / 0.01)) + 1)
    if joint_fault is not None and joint_fault[0] == "swap":
        i = joint_fault[1]
        tj[[i, i + 1]] = tj[[i + 1, i]]
    q = q_true(tj - TR0)
    tf = TR0 + 0.002 * np.arange(int(round(duration / 0.002)) + 1)
    f = force_recorded(tf - TR0)
    # the amplifier stamps by accumulating its period, so that the writer may omit the stamps
    # (TimeStampBytes = 0: the reader deduces last + 1/srate)
    n_e = int(round(duration / 0.001)) + 1
    te_dev = np.cumsum(np.full(n_e, 0.001)) - 0.001 + (TR0 - XDF_EMG_OFFSET)
    ev = emg_values(n_e, seed=1)
    offs = lambda t_dev, off: [(float(c), off) for c in np.arange(t_dev[0], t_dev[-1] + 1.0, 1.0)]
    mt = np.array([TR0 + t for t, _ in markers])
    streams = [
        XDFStream(
            "ArmJoints",
            "Mocap",
            "double64",
            100.0,
            tj - XDF_JOINT_OFFSET,
            q,
            labels=list(JOINT_NAMES) if labels else None,
            clock_offsets=offs(tj - XDF_JOINT_OFFSET, XDF_JOINT_OFFSET),
        ),
        XDFStream(
            "ForceSensor",
            "Force",
            "float32",
            500.0,
            tf - XDF_JOINT_OFFSET,
            f,
            labels=["Fx", "Fy", "Fz"],
            clock_offsets=offs(tf - XDF_JOINT_OFFSET, XDF_JOINT_OFFSET),
        ),
        XDFStream(
            "Amplifier",
            "EMG",
            "double64",
            1000.0,
            te_dev,
            ev,
            labels=["EMG1", "EMG2"] if labels else None,
            clock_offsets=offs(te_dev, XDF_EMG_OFFSET),
            omit_regular_stamps=True,
        ),
        XDFStream("Markers", "Markers", "string", 0.0, mt, [[m] for _, m in markers]),
    ]
    write_xdf(path, streams)
    return XDFSession(tj, q, tf, te_dev + XDF_EMG_OFFSET, ev, mt, [m for _, m in markers])
