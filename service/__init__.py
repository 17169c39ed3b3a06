"""fusewatch service: the bus, configuration, supervisor, workers and the command line."""

__version__ = "0.1.0"
