"""Rest-baseline subtraction and MVC normalisation of sEMG envelopes.

Procedure (``docs/emg.md``, "Calibration"):

1. Record a few seconds at rest (arm relaxed, supported) and one or more maximal voluntary
   contractions (MVC) of each muscle, with the same electrodes and envelope settings that will
   be used for the demonstrations.
2. Compute the envelopes (causal, as in the control loop); drop the first ``settle_s`` seconds
   of each recording (filter start-up transient).
3. ``baseline`` = median of the rest envelope per channel (the noise floor; the median ignores
   a short incidental twitch).
4. ``mvc`` = the ``percentile``-th percentile (default 95) of the MVC envelope per channel. A
   high percentile instead of the maximum makes the level robust to a single spike or motion
   artefact; with a 2-5 s MVC hold it is close to the plateau level.
5. ``apply(e) = (e - baseline) / (mvc - baseline)``, negative values (below rest) set to 0 by
   default. Rest maps to ~0 and MVC to ~1, so the co-contraction index (eq. 8) is ~0 at rest.

If ``mvc <= baseline`` on a channel the MVC recording shows no contraction on it (wrong
electrode, dead channel, swapped files): ``ValueError`` naming the channel.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hsmmgmr._validate import check_fs, finite_2d
from hsmmgmr.emg.envelopes import envelope as _envelope

__all__ = ["Calibration", "EnvelopeCalibration"]

FloatArray = NDArray[np.float64]

_FORMAT = "hsmmgmr.emg.Calibration/1"


@runtime_checkable
class EnvelopeCalibration(Protocol):
    """What the stiffness mapper needs of a calibration: :class:`Calibration` is one.

    Attributes
    ----------
    envelope_kind : str or None
        Envelope kind the levels were measured with (None: not recorded, not checked).
    fs : float or None
        Sampling rate (Hz) of the calibration recordings (None: not recorded, not checked).
    """

    envelope_kind: str | None
    fs: float | None

    def apply(self, envelope: ArrayLike) -> FloatArray:
        """Normalise a (T, C) envelope: rest -> 0, MVC -> 1 (same shape)."""
        ...


@dataclass
class Calibration:
    """Per-channel rest baseline and MVC level of sEMG envelopes.

    Build it with :meth:`from_envelopes` or :meth:`from_recordings`; ``apply`` normalises.

    Attributes
    ----------
    baseline : ndarray, shape (C,)
        Envelope level at rest (envelope units).
    mvc : ndarray, shape (C,)
        Envelope level at MVC (same units), ``mvc > baseline``.
    channel_names : list of str
        Names used in messages and stored with the calibration.
    envelope_kind : str or None
        Envelope kind the levels were measured with (None if built from envelopes directly).
    envelope_options : dict
        Envelope options used (JSON-serialisable values only).
    fs : float or None
        Sampling rate (Hz) of the calibration recordings.
    percentile : float
        Percentile of the MVC envelope used for ``mvc``.
    """

    baseline: FloatArray
    mvc: FloatArray
    channel_names: list[str] = field(default_factory=list)
    envelope_kind: str | None = None
    envelope_options: dict[str, Any] = field(default_factory=dict)
    fs: float | None = None
    percentile: float = 95.0

    def __post_init__(self) -> None:
        self.baseline = np.array(self.baseline, dtype=np.float64).reshape(-1)
        self.mvc = np.array(self.mvc, dtype=np.float64).reshape(-1)
        if self.baseline.shape != self.mvc.shape:
            raise ValueError(
                f"baseline and mvc differ in length: {self.baseline.size} vs {self.mvc.size}"
            )
        if not self.channel_names:
            self.channel_names = [f"ch{i}" for i in range(self.baseline.size)]
        self.channel_names = [str(n) for n in self.channel_names]
        if len(self.channel_names) != self.baseline.size:
            raise ValueError(
                f"{len(self.channel_names)} channel names for {self.baseline.size} channels"
            )
        for name, arr in (("baseline", self.baseline), ("mvc", self.mvc)):
            if not np.isfinite(arr).all():
                i = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise ValueError(f"{name} of channel {self.channel_names[i]!r} is not finite")
        bad = np.flatnonzero(self.mvc <= self.baseline)
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"channel {self.channel_names[i]!r} (index {i}): MVC level {self.mvc[i]:.6g} is "
                f"not above the rest baseline {self.baseline[i]:.6g}; the MVC recording shows no "
                "contraction on this channel (check electrode placement, the channel order and "
                "that rest and MVC files are not swapped)"
            )

    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return int(self.baseline.size)

    @property
    def span(self) -> FloatArray:
        """``mvc - baseline`` per channel (> 0)."""
        return self.mvc - self.baseline

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def from_envelopes(
        cls,
        rest_envelope: ArrayLike,
        mvc_envelope: ArrayLike,
        *,
        percentile: float = 95.0,
        channel_names: list[str] | None = None,
        **meta: Any,
    ) -> Calibration:
        """Calibration from envelopes of a rest and an MVC recording.

        Parameters
        ----------
        rest_envelope : array_like, shape (T_rest, C)
        mvc_envelope : array_like, shape (T_mvc, C)
        percentile : float, default 95
            Percentile of the MVC envelope taken as the MVC level, in (0, 100].
        channel_names : list of str, optional
        **meta
            ``envelope_kind``, ``envelope_options``, ``fs`` to store.
        """
        rest = finite_2d(rest_envelope, "rest_envelope", min_rows=1)[0]
        mvc = finite_2d(mvc_envelope, "mvc_envelope", min_rows=1)[0]
        if rest.shape[1] != mvc.shape[1]:
            raise ValueError(
                f"rest_envelope has {rest.shape[1]} channels, mvc_envelope {mvc.shape[1]}"
            )
        q = float(percentile)
        if not 0.0 < q <= 100.0:
            raise ValueError(f"percentile must be in (0, 100], got {percentile!r}")
        return cls(
            baseline=np.median(rest, axis=0),
            mvc=np.percentile(mvc, q, axis=0),
            channel_names=list(channel_names or []),
            percentile=q,
            **meta,
        )

    @classmethod
    def from_recordings(
        cls,
        rest: ArrayLike,
        mvc: ArrayLike | list[ArrayLike],
        fs: float,
        *,
        kind: str = "paper",
        settle_s: float = 1.0,
        percentile: float = 95.0,
        channel_names: list[str] | None = None,
        **envelope_options: Any,
    ) -> Calibration:
        """Calibration from raw rest and MVC recordings (causal envelopes, as in streaming).

        Parameters
        ----------
        rest : array_like, shape (T_rest, C)
            Raw sEMG at rest.
        mvc : array_like, shape (T_mvc, C), or a list of them
            Raw sEMG of maximal contractions; with a list (e.g. one MVC per muscle) the
            envelopes are concatenated before the percentile is taken.
        fs : float
            Sampling rate (Hz).
        kind : str, default "paper"
            Envelope kind; ``**envelope_options`` as in :class:`hsmmgmr.emg.Envelope`.
        settle_s : float, default 1.0
            Seconds dropped at the start of each envelope (start-up transient of the filters).
        percentile, channel_names : see :meth:`from_envelopes`.
        """
        fs = check_fs(fs)
        skip = int(round(float(settle_s) * fs))
        mvcs = mvc if isinstance(mvc, list) else [mvc]

        def env(x: ArrayLike, name: str) -> FloatArray:
            raw = finite_2d(x, name, min_rows=1)[0]
            if raw.shape[0] <= skip:
                raise ValueError(
                    f"{name} has {raw.shape[0]} samples, not more than settle_s * fs = {skip}"
                )
            return _envelope(raw, fs, kind=kind, causal=True, **envelope_options)[skip:]

        rest_env = env(rest, "rest")
        mvc_env = np.concatenate([env(m, f"mvc[{i}]") for i, m in enumerate(mvcs)], axis=0)
        opts = {k: v for k, v in envelope_options.items() if _jsonable(v)}
        return cls.from_envelopes(
            rest_env,
            mvc_env,
            percentile=percentile,
            channel_names=channel_names,
            envelope_kind=kind,
            envelope_options=opts,
            fs=fs,
        )

    # -- use -----------------------------------------------------------------------------------
    def apply(self, envelope: ArrayLike, *, clip_negative: bool = True) -> FloatArray:
        """Normalise an envelope: ``(e - baseline) / (mvc - baseline)``.

        Parameters
        ----------
        envelope : array_like, shape (T, C) or (C,)
            Envelope in the units of the calibration.
        clip_negative : bool, default True
            Set values below the rest baseline to 0 (not above 1: exceeding the calibration MVC
            is information, not an error).

        Returns
        -------
        ndarray, same shape: rest ~0, MVC ~1 (dimensionless).
        """
        e = np.asarray(envelope, dtype=np.float64)
        if e.shape[-1:] != (self.n_channels,):
            raise ValueError(
                f"envelope must have {self.n_channels} channels in its last axis, got {e.shape}"
            )
        if not np.isfinite(e).all():
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(e))[0])
            raise ValueError(f"envelope has a non-finite value at index {idx}")
        out = e - self.baseline  # a new array: the in-place steps below never touch `envelope`
        out /= self.span
        if clip_negative:
            np.maximum(out, 0.0, out=out)
        return out

    # -- persistence ---------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary (round-trips through :meth:`from_dict`)."""
        return {
            "format": _FORMAT,
            "baseline": self.baseline.tolist(),
            "mvc": self.mvc.tolist(),
            "channel_names": list(self.channel_names),
            "envelope_kind": self.envelope_kind,
            "envelope_options": dict(self.envelope_options),
            "fs": self.fs,
            "percentile": self.percentile,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Calibration:
        """Inverse of :meth:`to_dict`; checks the format tag."""
        if d.get("format") != _FORMAT:
            raise ValueError(f"not a calibration dictionary (format {d.get('format')!r})")
        return cls(
            baseline=np.asarray(d["baseline"], dtype=np.float64),
            mvc=np.asarray(d["mvc"], dtype=np.float64),
            channel_names=list(d.get("channel_names") or []),
            envelope_kind=d.get("envelope_kind"),
            envelope_options=dict(d.get("envelope_options") or {}),
            fs=None if d.get("fs") is None else float(d["fs"]),
            percentile=float(d.get("percentile", 95.0)),
        )

    def save(self, path: str | Path) -> None:
        """Write as JSON (floats written with full precision by ``json``), atomically."""
        from hsmmgmr._atomic import atomic_write

        with atomic_write(path, "w") as fh:
            fh.write(json.dumps(self.to_dict(), indent=2))

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a file written by :meth:`save`."""
        p = Path(path)
        try:
            d = json.loads(p.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{p}: not valid JSON ({exc})") from exc
        try:
            return cls.from_dict(d)
        except (KeyError, ValueError) as exc:
            raise ValueError(f"{p}: {exc}") from exc


def _jsonable(v: Any) -> bool:
    try:
        json.dumps(v)
    except TypeError:
        return False
    return True
