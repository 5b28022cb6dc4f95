"""What a plan gives back: the :class:`~cvtplan.ocp.outputs.result.PlanResult`, its figures,
the quasi-static figures, and the all-or-nothing output files.  See ``cvtplan.ocp``'s
docstring for the map of the rooms."""
