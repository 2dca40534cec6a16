"""System assembly: running the WallMo SSP under FMI masters, checking it, plotting results.

Unlike the core, this subpackage uses fmpy, lxml and matplotlib; it is not
bundled into the FMUs.
"""
