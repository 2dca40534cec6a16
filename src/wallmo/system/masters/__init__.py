"""Running the SSP under the FMI masters (fmpy, libcosim), substituting users' FMUs."""
