"""wallmo's acceptance suite: fixed scenarios and pass/fail criteria for the system with your FMUs.

Run it with ``wallmo accept [--fmu COMPONENT=FILE ...]`` (a markdown summary with a plot per
failed case, and pytest's JUnit XML), or with pytest itself::

    pytest --pyargs wallmo.acceptance --wallmo-fmu controller=My.fmu --junitxml=report.xml

The cases (:data:`wallmo.acceptance.cases.CASES`) and what each must meet
(:mod:`wallmo.acceptance.criteria`: the panel as the plant measured it, against the path the
scenario's primitive and the measured start pose define; a candidate's own x_ref, y_ref, theta_ref
decide nothing):

* ``install``: the three-step installation (Move, Slide, Lift) at operator speeds ends with
  the panel top within 1.5 mm of its seat and the panel within 1 mrad of vertical;
* ``<primitive><direction><s_max>-<payload>kg``: the saturation study's strokes (fast Lift
  at 3 and 4.32 m/s, Slide at 3 rad/s, Move at 1.5 m/s, both directions) at 40, 90 and
  130 kg: the panel stays within 1.5 mm and 1 mrad of its path and makes the progress its
  stick asks for (Lift up, the stick held: 0.3 m within the run; a released stroke: at rest
  by 0.6 s, between 10 % and 150 % of the distance asked, the way it was asked);
* every run above: no joint at an end stop, no NaN or infinite value in any result column, and
  every drive effort within its limit (Table 3: 1000 N.m, 3600 N, 412 N.m);
* ``startup-hold``: the controller, stick at full deflection, commands zero joint speeds
  while its plant measurements are not a valid state (all 0.0, as a master sends before
  its first exchange; joints outside their ranges);
* ``bad-inputs-<component>``: each component, in a separate process that must not crash,
  refuses a non-finite Real input (fmi2Discard, fmi2Error or fmi2Fatal) or copes with it
  (fmi2OK or fmi2Warning, finite outputs, the arm not moved).

docs/acceptance.md says why each threshold is what it is, with our strategies' numbers.
"""
