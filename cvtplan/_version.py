"""The version of cvtplan, in one place: pyproject.toml reads it (``[tool.setuptools.dynamic]``)."""
__version__ = "0.1.0"
