"""The formulation of the planner's optimal control problem: the problem (decision
variables, constraints, objective), the collocation schemes and the NLP on the collocation
grid.  See ``cvtplan.ocp``'s docstring for the map of the rooms."""
