"""rover-cosim: co-simulation master, trajectory source, reference model and CLI."""
__version__ = "0.1.0"
