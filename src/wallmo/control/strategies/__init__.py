"""The controller's strategies: each law is one class behind :class:`Strategy`'s interface.

:data:`STRATEGIES` maps the controller FMU's ``strategy`` parameter to the
class; adding a law is its own module here and one entry in that table
(docs/core.md, "Adding a strategy").
"""
from __future__ import annotations

from .base import Inputs, PathStep, Strategy
from .nominal import Nominal
from .paper import Paper
from .robust import Robust

#: Strategy classes by the controller FMU's ``strategy`` id.
STRATEGIES: dict[int, type[Strategy]] = {0: Nominal, 1: Paper, 2: Robust}

__all__ = ["STRATEGIES", "Inputs", "Nominal", "Paper", "PathStep", "Robust", "Strategy"]
