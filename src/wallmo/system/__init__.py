"""System assembly, in rooms (docs/architecture.md): the SSP format and its checks (``ssp``),
running the SSP under the FMI masters and substituting users' FMUs (``masters``), building the
FMUs (``fmu_build``), what goes to other tools (``export``), the studies (``studies``) and
presentation (``presentation``).

Unlike the core, this subpackage uses fmpy, lxml and matplotlib; it is not bundled into the FMUs.
"""
