"""Defaults and choices of ``plpipe simulate``, in a module of their own so that ``--help`` shows them without importing numpy."""

import enum

DEFAULT_DURATION_S = 60.0  # [s] a real weaving log's length
DEFAULT_RATE_HZ = 1000.0  # [Hz] reference encoder sampling rate
DEFAULT_BIAS_SCALE = 1.0  # [1] the homing biases as drawn (or as the set-up has them)


class Biases(enum.Enum):
    """Where the injected homing biases come from."""

    DRAWN = "drawn"  #: drawn from the seed (seed 0: the set-up's own), see :func:`plpipe.simulate.model.seeded_biases`
    REFERENCE = "reference"  #: the set-up's own, the same for every seed
