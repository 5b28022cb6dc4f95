"""Routes: speed and ratio planned together under a time budget (the second OCP, in
distance), its dynamic-programming check and its outputs.  See ``cvtplan.ocp``'s docstring
for the map of the rooms."""
