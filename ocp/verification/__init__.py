"""A schedule checked independently of the NLP: evaluated on the mission, verified between
the collocation points, re-simulated, the pointwise (quasi-static) optimum and dynamic
programming.  See ``cvtplan.ocp``'s docstring for the map of the rooms."""
