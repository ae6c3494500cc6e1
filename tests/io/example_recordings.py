"""Write the example recordings of docs/own_data.md, "From a ROS bag / an XDF session":

    python -m tests.io.example_recordings DIR      (from the repository root)

writes ``DIR/reach_ros2/`` (a ROS 2 bag, MCAP, the ROS 2 default) and ``DIR/reach.xdf`` (a Lab
Streaming Layer session). Both hold two reaches of the 2-joint planar arm of
tests/data/robots/planar_2link.urdf (shoulder 0 -> 0.6 rad, elbow 0.4 -> 0.9 rad in 2 s,
minimum jerk, then a 0.5 s hold), with the arm returned to the start in between, and raw
biceps/triceps sEMG at 1 kHz whose co-contraction rises towards the end of each reach. The sEMG
is synthetic (Gaussian noise scaled by an activation envelope; seeded, so the files are the
same on every run).

* ROS 2 bag: ``/joint_states`` (sensor_msgs/JointState, 100 Hz), ``/emg``
  (std_msgs/Float64MultiArray, one sample per message, channels named by the layout label
  ``biceps,triceps``), ``/demo_active`` (std_msgs/Bool: True when a reach starts, False when it
  ends); the JointState stamps and the receive times of the other topics are one clock.
* XDF: stream ``ArmJoints`` (joint angles, 100 Hz, labels ``shoulder``, ``elbow``, on the robot
  PC's clock), ``Amplifier`` (``EMG1``, ``EMG2`` at 1 kHz on the amplifier's clock, 7.25 s
  behind the recorder's: the file's ClockOffset chunks say so) and ``Markers`` (``start`` /
  ``stop`` strings).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from tests.io.xdf_writer import XDFStream, write_xdf

REACHES = ((0.5, 3.0), (4.5, 7.0))  # (start, stop) of each demonstration, s
DURATION = 7.5
Q_START, Q_END = np.array([0.0, 0.4]), np.array([0.6, 0.9])
AMP_OFFSET = 7.25  # amplifier clock + 7.25 s = recorder clock


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def trajectory(t: np.ndarray) -> np.ndarray:
    """(N, 2) joint angles: reach in 2 s after each start, hold, return between the reaches."""
    (a1, b1), (a2, _) = REACHES
    s = np.select(
        [t < b1, t < a2],
        [_min_jerk((t - a1) / 2.0), 1.0 - _min_jerk((t - b1) / 1.2)],  # reach; return
        _min_jerk((t - a2) / 2.0),  # the second reach
    )
    return Q_START + s[:, None] * (Q_END - Q_START)


def emg(t: np.ndarray, seed: int) -> np.ndarray:
    """(N, 2) raw biceps/triceps sEMG, mV: a rest level plus co-contraction late in each reach."""
    act = np.full_like(t, 0.05)
    for a, b in REACHES:
        act += 0.6 * np.clip((t - (a + 1.0)) / (b - a - 1.0), 0.0, 1.0) * (t <= b)
    rng = np.random.default_rng(seed)
    return rng.normal(size=(t.size, 2)) * np.column_stack([act, 0.8 * act])


def write_ros2(path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    t0 = 1_700_000_000_000_000_000
    tj = np.arange(0, int(DURATION * 100) + 1) / 100.0
    te = np.arange(0, int(DURATION * 1000) + 1) / 1000.0
    q, x = trajectory(tj), emg(te, seed=0)
    dim = T["std_msgs/msg/MultiArrayDimension"](label="biceps,triceps", size=2, stride=2)
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
    msgs = []
    for k, t in enumerate(tj):
        ns = t0 + int(round(t * 1e9))
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        m = T["sensor_msgs/msg/JointState"](
            header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=""),
            name=["shoulder", "elbow"],
            position=q[k].copy(),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )
        msgs.append((ns, "/joint_states", m))
    for k, t in enumerate(te):
        m = T["std_msgs/msg/Float64MultiArray"](layout=layout, data=x[k].copy())
        msgs.append((t0 + int(round(t * 1e9)), "/emg", m))
    for a, b in REACHES:
        for t, on in ((a, True), (b, False)):
            msgs.append((t0 + int(round(t * 1e9)), "/demo_active", T["std_msgs/msg/Bool"](data=on)))
    types = {
        "/joint_states": "sensor_msgs/msg/JointState",
        "/emg": "std_msgs/msg/Float64MultiArray",
        "/demo_active": "std_msgs/msg/Bool",
    }
    msgs.sort(key=lambda m: m[0])
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {name: w.add_connection(name, typ, typestore=ts) for name, typ in types.items()}
        for ns, topic, m in msgs:
            w.write(conns[topic], ns, ts.serialize_cdr(m, types[topic]))


def write_session(path: Path) -> None:
    rec0 = 1234.0  # the recorder's LSL clock at the start
    tj = rec0 + np.arange(0, int(DURATION * 100) + 1) / 100.0
    te = rec0 + np.arange(0, int(DURATION * 1000) + 1) / 1000.0
    q, x = trajectory(tj - rec0), emg(te - rec0, seed=1)
    off = lambda t, o: [(float(c), o) for c in np.arange(t[0], t[-1], 2.0)]
    marks = [(rec0 + t, w) for a, b in REACHES for t, w in ((a, "start"), (b, "stop"))]
    streams = [
        XDFStream(
            "ArmJoints", "Mocap", "double64", 100.0, tj, q, ["shoulder", "elbow"], off(tj, 0.0)
        ),
        XDFStream(
            "Amplifier",
            "EMG",
            "float32",
            1000.0,
            te - AMP_OFFSET,
            x,
            ["EMG1", "EMG2"],
            off(te - AMP_OFFSET, AMP_OFFSET),
        ),
        XDFStream(
            "Markers",
            "Markers",
            "string",
            0.0,
            np.array([t for t, _ in marks]),
            [[w] for _, w in marks],
        ),
    ]
    write_xdf(path, streams)


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m tests.io.example_recordings DIR", file=sys.stderr)
        return 2
    out = Path(argv[0])
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "reach_ros2"
    if bag.exists():
        import shutil

        shutil.rmtree(bag)  # rosbags' writer only creates new bags
    write_ros2(bag)
    write_session(out / "reach.xdf")
    print(f"wrote {bag}/ (ROS 2 bag, MCAP) and {out / 'reach.xdf'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
