"""The paper's powertrain physics (Pentzer & Brennan), written once for floats, numpy
arrays and CasADi symbols.  See each module's docstring for the equations it implements."""
from .design import Configuration, resolve
from .errors import ConvergenceError, InfeasibleError, InputError
from .params import Parameters, load, paper_preset, to_toml
from .terrain import TERRAINS, terrain_by_name

__all__ = ["Configuration", "resolve", "ConvergenceError", "InfeasibleError", "InputError",
           "Parameters", "load", "paper_preset", "to_toml", "TERRAINS", "terrain_by_name"]
