"""Content fingerprints of arrays that survive CPU-dependent rounding.

A dataset built, or a model's training data loaded, on another kind of CPU can differ in the last bits of its
floats (NumPy's float64 exp and tanh and MKL's matmuls dispatch to AVX-512 or AVX2 kernels that round
differently), so a byte checksum cannot tell "built on another CPU" from "other data". A fingerprint
keeps everything that rounding cannot change exact (names, shapes, dtypes, attributes, non-float arrays such as
episode ends) in one sha256 and reduces each float array key to [sum |x|, sum x^2], compared with a relative
tolerance. Used by the dataset manifest (`eor_envs.data.manifest`) and the learned-model files.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

# CPU-dependent rounding moved these sums by <= 3e-10 relative (Hopper medium, AVX-512 vs AVX2 builds).
CONTENT_RTOL = 1e-6


class Fingerprint:
    """Accumulates exact parts and float sums: `add_exact(text)`, `add_array(key, array)`, then `result()`."""

    def __init__(self):
        self._exact = hashlib.sha256()
        self._floats: dict[str, list[float]] = {}

    def add_exact(self, text: str) -> None:
        self._exact.update(text.encode())

    def add_array(self, key: str, array: np.ndarray) -> None:
        """Shape and dtype exactly; a float array into the sums of `key` (several arrays may share a key, e.g. one
        per episode), any other array byte for byte."""
        array = np.asarray(array)
        self.add_exact(f"{key}:{array.shape}:{array.dtype.str}")
        if array.dtype.kind == "f":
            a = np.abs(array.astype(np.float64))
            sums = self._floats.setdefault(key, [0.0, 0.0])
            sums[0] += float(a.sum())
            sums[1] += float((a * a).sum())
        else:
            self._exact.update(np.ascontiguousarray(array).tobytes())

    def result(self) -> dict:
        return {"exact": self._exact.hexdigest(), "floats": {k: list(v) for k, v in self._floats.items()}}


def compare_fingerprints(expected: dict, actual: dict, what: str, rtol: float = CONTENT_RTOL) -> list[str]:
    """Problems (empty: the same content up to rounding) between two `Fingerprint.result()`s of `what`."""
    if expected["exact"] != actual["exact"]:
        return [f"{what} content differs: names, shapes, dtypes, attributes or non-float arrays (e.g. episode ends)"]
    keys = sorted(set(expected["floats"]) | set(actual["floats"]))
    return [f"{what} content differs: {key} sums {actual['floats'].get(key)} vs {expected['floats'].get(key)}"
            for key in keys
            if key not in expected["floats"] or key not in actual["floats"]
            or not all(math.isclose(a, e, rel_tol=rtol, abs_tol=1e-300)
                       for a, e in zip(actual["floats"][key], expected["floats"][key], strict=True))]
