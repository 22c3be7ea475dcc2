"""The one source of the version: pyproject.toml reads it, ``selfcal --version`` and result files print it."""

__version__ = "0.2.0"
