"""The studies: the saturation study, its cases, the achievable and time-optimal bounds, sweeps."""
