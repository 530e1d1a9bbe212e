"""Plain JSON values from the packages' objects: dataclasses, numpy arrays and scalars,
tuples and paths become dicts, lists, Python numbers and strings. One converter for the
library's configuration keys, the design records, the network's response.json and the
design checkpoints' keys.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np


def plain(value, *, nonfinite_to_none: bool = False):
    """``value`` as plain JSON values; with ``nonfinite_to_none``, NaN and infinities
    become None (JSON has neither; design.json and response.json write null)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name), nonfinite_to_none=nonfinite_to_none)
                for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): plain(v, nonfinite_to_none=nonfinite_to_none) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, nonfinite_to_none=nonfinite_to_none) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist(), nonfinite_to_none=nonfinite_to_none)
    if isinstance(value, np.generic):
        return plain(value.item(), nonfinite_to_none=nonfinite_to_none)
    if isinstance(value, Path):
        return str(value)
    if nonfinite_to_none and isinstance(value, float) and not math.isfinite(value):
        return None
    return value
