"""The optimal-control side of cvtplan: the planner, its solvers, the controllers and the studies.

Layout: each folder is a room, and a room imports only the rooms below it in this list
(``tests/test_layout.py``), with no import circles between modules.  Below ``cvtplan.ocp``:
``cvtplan.messages`` (errors and the words of messages), ``cvtplan.runtime`` (signals, the
progress callback and its printer, input and output files), ``cvtplan.models`` (the physics:
equations only) with ``cvtplan.parameters`` (the parameter sets, their schema, the CVT
efficiency table's reader), and ``cvtplan.missions``.  Then, in ``ocp/``: ``options.py``,
``ocp/formulation/``, ``ocp/solvers/``, ``ocp/verification/``, ``ocp/outputs/``, ``plan.py``,
``ocp/routes/``, ``ocp/controllers/``, ``ocp/studies/``, and at the top ``cvtplan/cli/``.
Progress reaches every room as an injected callback (``progress``, :mod:`cvtplan.runtime.progress`):
only the command line and ``cvtplan.*`` name the printer.

The planner, ``ocp/``
    ``options.py``        ``PlanOptions`` and ``SolverOptions``, and the one loader/validator of the
                          options users set (CLI, sweep, check); light: the CLI's parser reads it
    ``plan.py``           ``plan()``: the orchestration

The formulation, ``ocp/formulation/``
    ``problem.py``        the problem: decision variables, constraints, objective
    ``collocation.py``    collocation points and weights (Radau IIA, Gauss-Legendre)
    ``transcription.py``  the NLP on the collocation grid

The verification, ``ocp/verification/`` (a schedule checked independently of the NLP)
    ``evaluate.py``       a schedule evaluated on the mission (limits, energy)
    ``verify.py``         the schedule checked between the collocation points, its energy error
    ``resimulate.py``     scipy re-simulation of a schedule
    ``quasi_static.py``   the pointwise optimum (Figs. 2-4)
    ``dp.py``             dynamic programming, the independent check of the optimum

The outputs and figures, ``ocp/outputs/``
    ``result.py``         ``PlanResult``: the schedule, energies, ``endurance()``, its files
    ``plan_figures.py``   the figure of a plan
    ``quasi_static_figures.py``  the figures of the quasi-static optimum
    ``output.py``         all-or-nothing output files (JSON, CSV, figures) and stderr hygiene

The routes, ``ocp/routes/`` (the second OCP: distance the independent variable)
    ``route.py``          speed and ratio planned together under a time budget (``plan_route``)
    ``route_dp.py``       dynamic programming over (distance, speed), the route OCP's independent check
    ``route_output.py``   a route plan's table, verdict, figure and Pareto files

The NLP solvers, ``ocp/solvers/``
    ``solve.py``          ``SolverOptions``, the solve (which solver runs), IPOPT, failures in words
    ``interior.py``       the banded primal-dual interior-point method (the default NLP solver)
    ``banded.py``         what it asks of an NLP (``BandedNlp``), and ``CasadiNlp`` for any small CasADi NLP
    ``planner_nlp.py``    the planner's transcription as a banded NLP, ``solve_interior``
    ``bordered_nlp.py``   any NLP with a global graph and a border (co-design, route) as a bordered band

The controllers a robot runs, ``ocp/controllers/``
    ``policy.py``         ``Policy``: the optimal ratio tabulated against speed and force, slewed
    ``policy_limits.py``  the table's grid limits (light: the CLI's help reads them)
    ``policy_c.py``       the table as a self-contained C99 header (policy.h)
    ``policy_eval.py``    the policy driven causally over a mission, against the optimum
    ``mpc.py``            ``RecedingHorizon``: the planner re-solved every step over a preview
    ``route_mpc.py``      ``run_route_mpc``: speed and ratio replanned over a route's preview (metres)

The studies, ``ocp/studies/`` (library code: they never import the command line)
    ``reproduce.py``      the paper's study: the two robots and everything the claims read
    ``claims.py``         the paper's claims with their tolerances, judged
    ``reproduction_report.py``  the ``reproduce`` outputs: figures, JSON document, markdown
    ``effective.py``      eq. 27, the effective efficiency over a speed histogram
    ``sweep.py``          ``run_sweep`` and the sweep's public names; it is split into
    ``sweep_config.py``   (the file and its cases), ``sweep_workers.py`` (running them),
    ``sweep_outputs.py``  (results.jsonl and the summary set), ``sweep_guard.py`` (signals, lock)
    ``check.py``          design requirements: their definitions, loading and evaluation
    ``sensitivity.py``    d(energy)/d(parameter) by the envelope theorem
    ``break_even.py``     the CVT mass and constant CVT efficiency at which the verdict flips
    ``optimize.py``       co-design: each powertrain optimised for the user's missions (``cvtplan optimize``)
    ``preview.py``        the value of preview: energy against the controller's horizon
    ``calibrate.py``      the model fitted to measured motor current, cross-validated (``calibrate``, ``validate``)
    ``calibration_stats.py``  the calibration's statistics: prediction intervals, jackknife covariance
    ``calibration_doc.py``  calibration.json read and checked whole (validate, plan, optimize)
    ``uncertainty.py``    the CVT saving's interval from a calibration's covariance and prediction intervals
    ``plan_study.py``     ``cvtplan plan`` as one call: the plan, endurance, policy, break-even, interval
    ``commands.py``       the other commands as one call each, with the document their ``--json`` writes

The command line, ``cvtplan/cli/`` (a package of its own, beside this one; each ``*_command``
takes the parsed arguments and returns the exit code): ``main.py`` the parser, conventions and
dispatch; ``plan_command.py``, ``sweep_command.py``, ``check_command.py``,
``sensitivity_command.py``, ``policy_command.py``, ``optimize_command.py``, ``mpc_command.py``,
``calibrate_command.py``, ``route_command.py`` (``plan`` of a route), ``core_commands.py`` (curves, design, reproduce) and
``mission_commands.py`` (``mission synth/import/topics``).
"""
