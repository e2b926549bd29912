"""The package version, on its own so any layer can read it without the package's API."""

__version__ = "0.1.0"
