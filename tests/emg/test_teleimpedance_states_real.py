"""TeleImpedanceFSM on states from real Myo recordings (seed 000's device), and the Myo reader.

The states come from the real fist recordings of ``../shared/data/emg/myo_readings_dataset``
(read in place) through the causal pipeline of ``experiments.teleimpedance_button``:

- an isolated wrong state shorter than the FSM's confirmation window (``n_confirm`` samples)
  put into a real rest stream changes nothing, one as long as the window does act;
- on every real rest -> fist segment of the study (relaxed rest of ``0.txt``, then a recorded
  fist from its EMG onset) the FSM reaches ``high`` exactly
  ``(n_confirm - 1) / fs + ramp_time`` after the first sample of the first run of ``n_confirm``
  "up" states (its documented delay) when it starts from ``low``, and that within 1 s of the
  EMG onset.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hsmmgmr.emg.filters import envelope
from hsmmgmr.emg.myo import MYO_FS, label_periods, load_myo_readings
from hsmmgmr.emg.states import (
    DECREASING,
    FSM_HIGH,
    FSM_INCREASING,
    FSM_LOW,
    INCREASING,
    TeleImpedanceFSM,
    activation_states,
)

MYO = (
    Path(__file__).resolve().parents[2]
    / ".."
    / "shared"
    / "data"
    / "emg"
    / "myo_readings_dataset"
    / "_readings_right_hand"
)
pytestmark = pytest.mark.skipif(not MYO.is_dir(), reason=f"real data folder {MYO} not found")
SESSIONS = ("12345-1", "21547-1")
N_CONFIRM, RAMP = 20, 0.3


def _session_states(session: str):
    """States of the real fist file with the study's calibration of that session."""
    from experiments.teleimpedance_button import (
        DELTA_ACT,
        ENVELOPE_KIND,
        SLOPE_HALF_WINDOW,
        MyoOperator,
    )

    cal = MyoOperator(MYO, (session,)).sessions[0].calibration
    rec = load_myo_readings(MYO / session / "7.txt")
    a = np.linalg.norm(envelope(rec.emg, rec.fs, ENVELOPE_KIND, causal=True), axis=1)
    act, temp, n = activation_states(
        a, rec.fs, DELTA_ACT, cal.delta, -cal.delta, SLOPE_HALF_WINDOW, True, cal.lo, cal.hi
    )
    a_off = np.linalg.norm(envelope(rec.emg, rec.fs, ENVELOPE_KIND, causal=False), axis=1)
    return rec, act, temp, a_off, cal


def _fsm() -> TeleImpedanceFSM:
    return TeleImpedanceFSM(fs=MYO_FS, ramp_time=RAMP, n_confirm=N_CONFIRM)


@pytest.mark.parametrize("session", SESSIONS)
def test_isolated_wrong_state_shorter_than_window_is_removed(session: str) -> None:
    rec = load_myo_readings(MYO / session / "0.txt")
    from experiments.teleimpedance_button import (
        DELTA_ACT,
        ENVELOPE_KIND,
        SLOPE_HALF_WINDOW,
        MyoOperator,
    )

    cal = MyoOperator(MYO, (session,)).sessions[0].calibration
    a = np.linalg.norm(envelope(rec.emg, rec.fs, ENVELOPE_KIND, causal=True), axis=1)
    act, temp, _ = activation_states(
        a, rec.fs, DELTA_ACT, cal.delta, -cal.delta, SLOPE_HALF_WINDOW, True, cal.lo, cal.hi
    )
    # a real 6 s rest stretch (after the calibration part) whose states never confirm an
    # "up" on their own (0.txt has small incidental movements, data README)
    up = act & (temp != DECREASING)
    run = np.convolve(up.astype(int), np.ones(N_CONFIRM, int), "valid")
    width = int(6 * MYO_FS)
    starts = [
        s
        for s in range(int(11 * MYO_FS), run.size - width, int(MYO_FS))
        if run[s : s + width].max() < N_CONFIRM
    ]
    assert starts, "no quiet 6 s stretch in the rest recording"
    seg = slice(starts[0], starts[0] + width)
    base_cmd, base_st = _fsm().run(act[seg], temp[seg])
    assert np.all(base_st == FSM_LOW)
    i0 = 3 * int(MYO_FS)
    for length, acts in ((N_CONFIRM - 1, False), (N_CONFIRM, True)):
        a2, t2 = act[seg].copy(), temp[seg].copy()
        a2[i0 : i0 + length] = True  # wrong state: activated and increasing
        t2[i0 : i0 + length] = INCREASING
        cmd, st = _fsm().run(a2, t2)
        if acts:
            assert st[i0 + length - 1] == FSM_INCREASING and cmd.max() > 0.0
        else:
            np.testing.assert_array_equal(st, base_st)
            np.testing.assert_array_equal(cmd, base_cmd)


def _quiet_starts(rest: np.ndarray, cal, width: int) -> list[int]:
    """Starts (every 1 s, non-overlapping) of ``width``-sample stretches of a real rest
    recording whose states never confirm an "up" (no incidental movement)."""
    from experiments.teleimpedance_button import DELTA_ACT, ENVELOPE_KIND, SLOPE_HALF_WINDOW

    a = np.linalg.norm(envelope(rest, MYO_FS, ENVELOPE_KIND, causal=True), axis=1)
    act, temp, _ = activation_states(
        a, MYO_FS, DELTA_ACT, cal.delta, -cal.delta, SLOPE_HALF_WINDOW, True, cal.lo, cal.hi
    )
    run = np.convolve((act & (temp != DECREASING)).astype(int), np.ones(N_CONFIRM, int), "valid")
    out: list[int] = []
    s = int(MYO_FS)  # skip the filters' start-up
    while s + width < run.size:
        if run[s : s + width].max() < N_CONFIRM:
            out.append(s)
            s += width
        else:
            s += int(MYO_FS)
    return out


@pytest.mark.parametrize("session", SESSIONS)
def test_fsm_follows_real_transitions_within_documented_delay(session: str) -> None:
    from experiments.teleimpedance_button import (
        DELTA_ACT,
        ENVELOPE_KIND,
        SLOPE_HALF_WINDOW,
        MyoOperator,
    )

    sess = MyoOperator(MYO, (session,)).sessions[0]
    cal = sess.calibration
    delay = (N_CONFIRM - 1) + int(round(RAMP * MYO_FS))  # samples, documented in the class
    n_rest = int(4 * MYO_FS)
    lead = int(0.1 * MYO_FS)
    quiet = _quiet_starts(sess.rest[0], cal, n_rest)
    assert len(quiet) >= len(sess.grips)
    checked = 0
    for g, (grip, onset) in enumerate(sess.grips):
        # the study's real segment: relaxed rest (0.txt, a stretch without incidental
        # movements: the delay is defined from "low") then a recorded fist from its onset
        rest = sess.rest[0][quiet[g] : quiet[g] + n_rest]
        lead_g = min(lead, onset)
        x = np.concatenate([rest, grip[onset - lead_g :]])
        t_on = n_rest + lead_g  # sample of the recorded EMG onset in the spliced stream
        a = np.linalg.norm(envelope(x, MYO_FS, ENVELOPE_KIND, causal=True), axis=1)
        act, temp, _ = activation_states(
            a, MYO_FS, DELTA_ACT, cal.delta, -cal.delta, SLOPE_HALF_WINDOW, True, cal.lo, cal.hi
        )
        _, st = _fsm().run(act, temp)
        up = act & (temp != DECREASING)
        runs = np.convolve(up.astype(int), np.ones(N_CONFIRM, int), "valid")
        first = int(np.flatnonzero(runs == N_CONFIRM)[0])
        assert first > n_rest - lead, "the rest part confirmed an up state"
        assert st[first - 1] == FSM_LOW
        reach = first + int(np.flatnonzero(st[first:] == FSM_HIGH)[0])
        assert abs(reach - (first + delay)) <= 1, (reach, first + delay)
        assert 0 < (reach - t_on) / MYO_FS < 1.0
        checked += 1
    assert checked >= 4


def test_myo_reader_reads_the_real_file() -> None:
    rec = load_myo_readings(MYO / "21547-1" / "7.txt")
    assert rec.emg.shape == (11986, 8) and rec.emg.dtype == np.float64
    raw = np.loadtxt(MYO / "21547-1" / "7.txt", delimiter=",")
    np.testing.assert_array_equal(rec.emg, raw[:, :8])
    np.testing.assert_array_equal(rec.labels, raw[:, 8])
    per = label_periods(rec.labels)
    assert [p[2] for p in per] == [0, 7] * 6
    assert per[0][0] == 0 and per[-1][1] == rec.labels.size


def test_myo_reader_rejects_bad_files(tmp_path: Path) -> None:
    seven = tmp_path / "seven_channels.txt"
    seven.write_text("1,2,3,4,5,6,7,0\n1,2,3,4,5,6,7,0\n")
    with pytest.raises(ValueError, match="row 1 has 8 columns, expected 9"):
        load_myo_readings(seven)
    big = tmp_path / "big.txt"
    big.write_text("1,2,3,4,5,6,7,8,0\n1,2,300,4,5,6,7,8,0\n")
    with pytest.raises(ValueError, match="row 2, column 3 is 300"):
        load_myo_readings(big)
    txt = tmp_path / "text.txt"
    txt.write_text("1,2,3,4,5,6,7,x,0\n")
    with pytest.raises(ValueError, match="column 8 is 'x'"):
        load_myo_readings(txt)
    lab = tmp_path / "label.txt"
    lab.write_text("1,2,3,4,5,6,7,8,9\n")
    with pytest.raises(ValueError, match="not a gesture code"):
        load_myo_readings(lab)
    with pytest.raises(ValueError, match="fs"):
        load_myo_readings(seven, fs=0.0)
