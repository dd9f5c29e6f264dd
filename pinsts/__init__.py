"""pinsts: robot-assisted sit-to-stand by optimal control.

Reproduces and extends *Optimal Control Combining Emulation and Imitation to Acquire Physical
Assistance Skills*: anthropometric models (Table I) -> Pinocchio dynamics -> batch iLQR over control
primitives -> human assistance prediction (eq. 7) and robot controller (eq. 8) -> demonstrations,
1-NN warm start and imitation (eq. 9) -> the paper's experiments.
"""

from .anthropometry import Anthropometry, Segment, anthropometry
from .errors import PinstsError

__version__ = "0.1.0"
__all__ = ["Anthropometry", "PinstsError", "Segment", "__version__", "anthropometry"]
