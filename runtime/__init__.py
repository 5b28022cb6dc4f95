"""The machinery a command runs in, apart from what it computes.

``interrupts.py`` SIGINT/SIGTERM reported as such and never cutting a commit of outputs,
with :func:`~cvtplan.runtime.interrupts.say`, the command line's progress printer;
``progress.py`` the type of a progress callback and the no-op one (solvers, controllers and
studies take a callback, the caller injects the printer); ``files.py`` input files read with
errors the user can act on, output files written all or nothing.
"""
