"""Joystick profiles: the operator's mode, stick deflection alpha and speed knob over time.

A profile is a table of rows (time [s], mode, alpha [-], knob [-]), as in a
CSV file with the header ``time,mode,alpha,knob``:

* alpha in [-1, 1] and knob in [0, 1] are interpolated linearly between rows
  (the paper assumes alpha continuous); before the first row and after the
  last the end values hold;
* mode (0 hold, 1 Move, 2 Slide, 3 Lift) is piecewise constant: a row's mode
  holds from its time until the next row's;
* the mode may change only while alpha = 0, so a row that changes the mode
  must have alpha = 0 on it and on the row before;
* alpha may change by at most :data:`ALPHA_RATE_MAX` per second.

A bad profile raises :class:`ProfileError` (a ValueError) naming the file and
line when it loads.
"""
from __future__ import annotations

import bisect
import csv
import io
import math
import os
from dataclasses import dataclass
from typing import Iterable, Sequence

from ..control.primitives import Mode

#: Largest allowed stick rate |d alpha/dt| [1/s]: full deflection in 20 ms.
ALPHA_RATE_MAX = 50.0
#: The joystick modes as the numbers a profile holds.
_MODE_VALUES = tuple(int(m) for m in Mode)
COLUMNS = ("time", "mode", "alpha", "knob")


class ProfileError(ValueError):
    """A joystick profile that cannot be used; the message names file and line."""


@dataclass(frozen=True)
class Profile:
    """A validated joystick profile (see the module docstring)."""

    time: tuple[float, ...]
    mode: tuple[int, ...]
    alpha: tuple[float, ...]
    knob: tuple[float, ...]
    source: str = "<profile>"

    def __post_init__(self) -> None:
        validate_rows(zip(self.time, self.mode, self.alpha, self.knob), self.source,
                      first_line=1)

    @classmethod
    def from_rows(cls, rows: Iterable[Sequence[float]], source: str = "<rows>") -> "Profile":
        """From rows (time [s], mode, alpha, knob)."""
        rows = [tuple(r) for r in rows]
        if not rows:
            raise ProfileError(f"{source}: the profile has no rows")
        t, m, a, k = zip(*rows)
        return cls(tuple(float(v) for v in t), tuple(int(v) for v in m),
                   tuple(float(v) for v in a), tuple(float(v) for v in k), source)

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> "Profile":
        """Load a CSV profile; ProfileError names the file and line of any problem."""
        path = os.fspath(path)
        try:
            with open(path, newline="", encoding="utf-8-sig") as f:   # -sig: a spreadsheet's BOM
                text = f.read()
        except OSError as e:
            raise ProfileError(f"{path}: cannot read joystick profile: {e.strerror}") from None
        return cls.from_csv_text(text, path)

    @classmethod
    def from_csv_text(cls, text: str, source: str = "<csv>") -> "Profile":
        """Parse CSV text (header time,mode,alpha,knob; extra columns are ignored)."""
        reader = csv.reader(io.StringIO(text))
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ProfileError(f"{source}:1: empty file; expected header "
                               + ",".join(COLUMNS)) from None
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise ProfileError(f"{source}:1: missing column(s) {', '.join(missing)}; "
                               f"header is {','.join(header)!r}, expected {','.join(COLUMNS)}")
        idx = [header.index(c) for c in COLUMNS]
        rows, lines = [], []
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            try:
                vals = [row[j].strip() for j in idx]
            except IndexError:
                raise ProfileError(f"{source}:{line_no}: expected {len(header)} columns, "
                                   f"got {len(row)}") from None
            try:
                t, a, k = float(vals[0]), float(vals[2]), float(vals[3])
                m_f = float(vals[1])
            except ValueError:
                raise ProfileError(f"{source}:{line_no}: not a number in {','.join(vals)!r}") from None
            if m_f != int(m_f) if math.isfinite(m_f) else True:
                raise ProfileError(f"{source}:{line_no}: mode = {vals[1]!r} is not one of "
                                   f"{_MODE_VALUES}")
            rows.append((t, int(m_f), a, k))
            lines.append(line_no)
        if not rows:
            raise ProfileError(f"{source}:2: the profile has no rows")
        validate_rows(rows, source, lines=lines)
        t, m, a, k = zip(*rows)
        return cls(t, m, a, k, source)

    def to_csv(self, path: str | os.PathLike | None = None) -> str:
        """Write (and return) the profile as CSV text; floats keep full precision."""
        out = io.StringIO()
        out.write(",".join(COLUMNS) + "\n")
        for t, m, a, k in zip(self.time, self.mode, self.alpha, self.knob):
            out.write(f"{t!r},{m},{a!r},{k!r}\n")
        text = out.getvalue()
        if path is not None:
            with open(path, "w", encoding="utf-8", newline="") as f:
                f.write(text)
        return text

    @property
    def end_time(self) -> float:
        """Time of the last row [s]."""
        return self.time[-1]

    def start(self, t0: float = 0.0) -> tuple[int, float, float]:
        """(mode, alpha, knob) at the start time t0 [s] (the joystick interface of a run)."""
        return self.sample(t0)

    def step(self, t: float, h: float, pose=None) -> tuple[int, float, float]:
        """(mode, alpha, knob) at the end of the step [t, t + h]; a profile ignores the pose."""
        return self.sample(t + h)

    def sample(self, t: float) -> tuple[int, float, float]:
        """(mode, alpha, knob) at time t [s]."""
        times = self.time
        j = bisect.bisect_right(times, t) - 1
        if j < 0:
            return self.mode[0], self.alpha[0], self.knob[0]
        if j >= len(times) - 1:
            return self.mode[-1], self.alpha[-1], self.knob[-1]
        f = (t - times[j]) / (times[j + 1] - times[j])
        a = self.alpha[j] + f * (self.alpha[j + 1] - self.alpha[j])
        k = self.knob[j] + f * (self.knob[j + 1] - self.knob[j])
        return self.mode[j], a, k


def validate_rows(rows: Iterable[Sequence[float]], source: str, lines: Sequence[int] | None = None,
                  first_line: int = 2) -> None:
    """Raise ProfileError (with source:line) unless rows form a valid profile."""
    prev = None
    for n, (t, m, a, k) in enumerate(rows):
        line = lines[n] if lines is not None else first_line + n
        where = f"{source}:{line}"
        for name, v in (("time", t), ("alpha", a), ("knob", k)):
            if not math.isfinite(v):
                raise ProfileError(f"{where}: {name} = {v!r} is not a finite number")
        if t < 0:
            raise ProfileError(f"{where}: time = {t!r} s is negative")
        if m not in _MODE_VALUES:
            raise ProfileError(f"{where}: mode = {m!r} is not one of {_MODE_VALUES} "
                               "(0 hold, 1 Move, 2 Slide, 3 Lift)")
        if not -1.0 <= a <= 1.0:
            raise ProfileError(f"{where}: alpha = {a!r} is outside [-1, 1]")
        if not 0.0 <= k <= 1.0:
            raise ProfileError(f"{where}: knob = {k!r} is outside [0, 1]")
        if prev is not None:
            tp, mp, ap, _ = prev
            if not t > tp:
                raise ProfileError(f"{where}: time = {t!r} s does not increase "
                                   f"(previous row has {tp!r} s)")
            rate = abs(a - ap) / (t - tp)
            if rate > ALPHA_RATE_MAX * (1 + 1e-9):
                raise ProfileError(f"{where}: alpha jumps from {ap!r} to {a!r} in {t - tp:.6g} s, "
                                   f"a rate of {rate:.6g} 1/s > {ALPHA_RATE_MAX} 1/s allowed")
            if m != mp and (a != 0.0 or ap != 0.0):
                raise ProfileError(f"{where}: mode changes from {mp} to {m} while alpha != 0 "
                                   f"(alpha = {ap!r} -> {a!r}); release the stick first")
        prev = (t, m, a, k)
