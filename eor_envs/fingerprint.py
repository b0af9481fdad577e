"""Content fingerprints of arrays that survive CPU-dependent rounding.

A dataset built, or a model's training data loaded, on another kind of CPU can differ in the last bits of its
floats (NumPy's float64 exp and tanh and MKL's matmuls dispatch to AVX-512 or AVX2 kernels that round
differently), so a byte checksum cannot tell "built on another CPU" from "other data". A fingerprint
keeps everything that rounding cannot change exact (names, shapes, dtypes, attributes, non-float arrays such as
episode ends) in one sha256 and reduces each float array key to [sum |x|, sum x^2, sum x, sum w x], compared with a
relative tolerance (the signed sums against sum |x|, as they may cancel to near 0). The last two see what the first
two cannot: a flipped sign, values reordered within or across the key's arrays (w_i = frac(i phi) is a fixed weight
of each value's position i among all the key's values, phi the golden ratio). Fingerprints recorded before
2026-12-22 hold only the first two; they are compared on those (weakly: sign and order unchecked). Used by the
dataset manifest (`eor_envs.data.manifest`), the learned-model files and `eor train`'s resume check.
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
        self._count: dict[str, int] = {}  # values of each float key so far: the next value's position

    def add_exact(self, text: str) -> None:
        self._exact.update(text.encode())

    def add_array(self, key: str, array: np.ndarray) -> None:
        """Shape and dtype exactly; a float array into the sums of `key` (several arrays may share a key, e.g. one
        per episode), any other array byte for byte."""
        array = np.asarray(array)
        self.add_exact(f"{key}:{array.shape}:{array.dtype.str}")
        if array.dtype.kind == "f":
            x = array.astype(np.float64).ravel()
            start = self._count.get(key, 0)
            self._count[key] = start + x.size
            w = (np.arange(start, start + x.size, dtype=np.float64) * _PHI) % 1.0
            a = np.abs(x)
            sums = self._floats.setdefault(key, [0.0, 0.0, 0.0, 0.0])
            sums[0] += float(a.sum())
            sums[1] += float((a * a).sum())
            sums[2] += float(x.sum())
            sums[3] += float((w * x).sum())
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
            or not _same_sums(actual["floats"][key], expected["floats"][key], rtol)]


def _same_sums(actual: list, expected: list, rtol: float) -> bool:
    """[sum |x|, sum x^2] relatively close; the signed sums, where both have them (a fingerprint from before
    2026-12-22 has not), within rtol of sum |x|: a sum that cancels to ~0 has no relative precision."""
    n = min(len(actual), len(expected))
    if n < 2 or not all(math.isclose(a, e, rel_tol=rtol, abs_tol=1e-300)
                        for a, e in zip(actual[:2], expected[:2], strict=True)):
        return False
    scale = max(abs(actual[0]), abs(expected[0]))
    return all(abs(a - e) <= rtol * scale for a, e in zip(actual[2:n], expected[2:n], strict=True))


_PHI = (math.sqrt(5.0) - 1.0) / 2.0  # position weights frac(i phi): evenly spread in [0, 1), never periodic
