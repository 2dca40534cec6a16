"""Saved state as declared fields: one list per class, walked by get_state and set_state.

A class lists what it must save to resume bit-identically in ``STATE``, a
tuple of :class:`Field`; :class:`Stateful` turns that list into a flat tuple
of numbers (what an FMU state stores) and back.  A field's kind is float, int
or bool (saved as 0/1), or a Stateful class: the field's object (or each of
its ``size`` objects) saves its own fields in their place.  Nested objects are
filled in place, so they keep what their constructor gave them (limits,
tuning); the walk follows each object's own class, so a field declared as a
base class may hold any subclass.
"""
from __future__ import annotations

from typing import ClassVar, Iterator, NamedTuple, Sequence


class Field(NamedTuple):
    """One saved attribute: ``name``; ``kind`` float, int, bool or a Stateful class;
    ``size`` None for one value, n for an n-tuple (n objects for a Stateful kind)."""

    name: str
    kind: type = float
    size: int | None = None


def _nested(kind: type) -> bool:
    return isinstance(kind, type) and issubclass(kind, Stateful)


class Stateful:
    """get_state/set_state over the fields a class declares in ``STATE``."""

    STATE: ClassVar[tuple[Field, ...]] = ()

    def get_state(self) -> tuple:
        """Everything needed to resume bit-identically, as a flat tuple of numbers."""
        out: list = []
        self._put(out)
        return tuple(out)

    def set_state(self, state: Sequence[float]) -> None:
        """Restore a state from :meth:`get_state` (ValueError if its length does not fit)."""
        values = tuple(state)
        it = iter(values)
        try:
            self._take(it)
        except StopIteration:
            raise ValueError(f"{type(self).__name__}: a state of {len(values)} values is too short")
        if next(it, None) is not None:
            raise ValueError(f"{type(self).__name__}: a state of {len(values)} values is too long")

    def _state_restored(self) -> None:
        """Recompute what derives from the saved fields (nothing by default)."""

    def _put(self, out: list) -> None:
        for f in self.STATE:
            value = getattr(self, f.name)
            for v in (value,) if f.size is None else value:
                if _nested(f.kind):
                    v._put(out)
                else:
                    out.append(int(v) if f.kind is bool else v)

    def _take(self, it: Iterator[float]) -> None:
        for f in self.STATE:
            if _nested(f.kind):
                value = getattr(self, f.name)
                for obj in (value,) if f.size is None else value:
                    obj._take(it)
            elif f.size is None:
                setattr(self, f.name, f.kind(next(it)))
            else:       # a list, not a generator, so that a short state raises StopIteration
                setattr(self, f.name, tuple([f.kind(next(it)) for _ in range(f.size)]))
        self._state_restored()


def state_size(cls: type) -> int:
    """Length of the state of ``cls``, counted from its declared fields (nested fields at the
    length of their declared class)."""
    return sum((f.size or 1) * (state_size(f.kind) if _nested(f.kind) else 1) for f in cls.STATE)
