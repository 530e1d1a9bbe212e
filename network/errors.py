"""Input errors of the network stage that have no more specific home."""


class NetworkInputError(ValueError):
    """Arrays or options passed to a network integrator are inconsistent or invalid."""
