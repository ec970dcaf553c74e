"""Settings read from the environment, checked the same way wherever they are read."""
from __future__ import annotations

import math
import os


def seconds_from_environment(variable: str, default: float) -> float:
    """The positive, finite number of seconds $`variable` holds, `default` where it is unset
    or empty; ValueError naming the variable otherwise."""
    text = os.environ.get(variable, "")
    if not text:
        return default
    try:
        seconds = float(text)
    except ValueError:
        seconds = math.nan
    if not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"{variable}={text!r}: expected a positive number of seconds")
    return seconds
