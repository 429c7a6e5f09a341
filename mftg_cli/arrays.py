"""The array types of the numerical core.

One name per element type, so every module speaks of the same arrays; an array's shape is
written in each function's docstring in the paper's symbols (arXiv 2303.12243).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["BoolArray", "ComplexArray", "FloatArray", "IntArray"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
ComplexArray = NDArray[np.complex128]
