"""What goes to other tools: reference results and the exported folder of portable FMUs."""
