"""Shared by the layer-2 tests: drive a slave class through initialization without FMI."""


def init_slave(slave, **params):
    """Set parameters, then setup experiment, enter and exit initialization mode; return the slave."""
    for k, v in params.items():
        setattr(slave, k, v)
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave
