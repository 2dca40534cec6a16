"""A scenario resolved once for a run: its Scenario, the values the FMUs get and its stick.

A run needs the same facts about its scenario in several places: the typed parameter values
the master gives the FMUs, whether the joystick FMU plays the stick as its built-in scenario
(by id) or needs a per-run copy with the profile embedded, the step and stop time, the targets
of the summary, the provenance.  :func:`resolve` decides them all from the scenario's name, the
run's parameters and the strategy, once, and the run hands the :class:`ResolvedScenario` down.
It is a module of its own because it is neither the SSP format (:mod:`..ssp.format`, which only
turns a Scenario into values) nor one master: both masters (:mod:`.run`, :mod:`.cosim_libcosim`) and
the API's candidate check read the same object.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Mapping

from ...control.controller import STRATEGY_IDS, strategy_name
from ...operation import scenarios
from ...operation.joystick import Profile
from ..ssp.format import fmu_values


@dataclass(frozen=True)
class ResolvedScenario:
    """A scenario as one run runs it.

    ``name``: the scenario's name (a key of :data:`wallmo.operation.scenarios.BUILDERS`); ``strategy``: the
    controller strategy's name; ``params``: the run's parameters as given (the builder's
    keywords, and ``profile``, the path of a joystick CSV); ``scenario``: the Scenario they make,
    with a given profile in place of its stick (and no operator); ``values``: the typed
    'component.variable' values a run gives our FMUs; ``plays_builtin_profile``: whether the
    joystick FMU plays this run's stick as its built-in scenario, so that no copy with the
    profile embedded is needed.  The dicts are this object's: read them, copy to change them.
    """

    name: str
    strategy: str
    params: dict[str, Any]
    scenario: scenarios.Scenario
    values: dict[str, Any]
    plays_builtin_profile: bool

    @property
    def profile_file(self) -> str | None:
        """The joystick CSV that replaces the scenario's stick, or None."""
        return self.params.get("profile")

    @property
    def needs_embedded_profile(self) -> bool:
        """Whether the joystick FMU must play a profile embedded in a per-run copy: a profile
        CSV is given, or the scenario's stick is not one it plays built in (an operator in the
        loop plays no profile)."""
        return self.scenario.operator is None and not self.plays_builtin_profile

    def without(self, key: str) -> "ResolvedScenario":
        """The same run without its parameter ``key`` (ValueError if the others need it)."""
        return resolve(self.name, self.strategy, {k: v for k, v in self.params.items() if k != key})


def resolve(name: str, strategy: str | int, params: Mapping[str, Any]) -> ResolvedScenario:
    """Scenario ``name`` run with the controller ``strategy`` (a name or an id) and ``params``
    (see :class:`ResolvedScenario`); ValueError, for the user, for an unknown scenario or
    strategy, a value the scenario refuses or a bad profile CSV."""
    builder_params = {k: v for k, v in params.items() if k != "profile"}
    sc = scenarios.get(name, **builder_params)
    builtin = (name in scenarios.SCENARIO_ID and sc.operator is None
               # with no parameter the stick is the built-in one; else the CSV an embedded copy
               # would hold (full precision, -0.0 kept) says it: equal text, equal run
               and (not builder_params or sc.profile.to_csv() == _builtin_profile_csv(name)))
    # an operator in the loop plays no profile: the joystick is told the task by id
    values = fmu_values(sc, scenarios.SCENARIO_ID[name] if builtin or sc.operator is not None else None)
    values["controller.strategy"] = STRATEGY_IDS[strategy_name(strategy)]
    profile = params.get("profile")
    if profile is not None:
        sc = sc.with_changes(profile=Profile.from_csv(profile), operator=None)
        values["joystick.scenario"] = 0         # the profile embedded in the joystick FMU
        builtin = False
    return ResolvedScenario(name, strategy_name(strategy), dict(params), sc, values, builtin)


@functools.lru_cache(maxsize=16)
def _builtin_profile_csv(name: str) -> str:
    """The stick profile the joystick FMU plays for its scenario ``name``, as CSV text."""
    return scenarios.get(name).profile.to_csv()
