"""Results pinned: every number ``solve``, ``extract`` and ``experiment`` print or write stays within 1e-9.

``golden.json`` is written by ``cases.py``; the cases drive the command line on simulated worlds, rendered
images and, when present, ../shared/data. It was first written before the reorganisation into core, vision,
lab and cli (which kept every result), then again when ``refined`` moved to one block Levenberg-Marquardt
for every loss (estimates moved by at most 3e-6 of their standard errors; see docs/benchmarks.md). A
difference here is a change of behaviour: find it, or, when it is intended, rewrite the golden file and
say why in the commit.
"""

from __future__ import annotations

import json
import math

import pytest

from cases import DATA_DIR, GOLDEN, compute
from helpers import HAS_CV2

RELATIVE = 1e-9
#: Absolute floor for values that are round-off around zero (skew of a skew-free fit, zero distortion).
ABSOLUTE = 1e-9

#: Cases whose numbers pass through many robust fits (``--loss huber|cauchy``, and extract's Huber rough
#: calibrations that place the template tracker's search windows) or are statistics over hundreds of
#: refinements of the paper's ill-conditioned two-point scene. A fit stops when the cost changes by less
#: than ``ftol`` relative, which fixes the parameters only to about its square root: a change of the last
#: bit of the start (any reordering of a sum) moves them by up to 1e-6 relative and changes the iteration
#: count. Measured when the architecture changed (scipy's trust-region solver then): at most 2e-5 relative.
LOOSE_CASES = {"rich-refined-huber", "rich-refined-cauchy", "extract-template", "experiment-image-noise",
               "experiment-vs-opencv"}
LOOSE_RELATIVE = 1e-4
#: Iteration counts of those fits are not pinned.
UNPINNED_KEYS = ("iterations",)


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def differences(expected, actual, where="", *, relative=RELATIVE, absolute=ABSOLUTE, unpinned=()):
    """Paths at which ``actual`` differs from ``expected`` beyond the tolerance."""
    options = {"relative": relative, "absolute": absolute, "unpinned": unpinned}
    if isinstance(expected, dict) and isinstance(actual, dict):
        found = [f"{where}: keys {sorted(set(expected) ^ set(actual))}"] if set(expected) != set(actual) else []
        for key in expected.keys() & actual.keys():
            if key not in unpinned:
                found += differences(expected[key], actual[key], f"{where}.{key}", **options)
        return found
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            return [f"{where}: {len(expected)} items, now {len(actual)}"]
        return [d for i, (e, a) in enumerate(zip(expected, actual))
                for d in differences(e, a, f"{where}[{i}]", **options)]
    e, a = _number(expected), _number(actual)
    if e is not None and a is not None and not isinstance(expected, bool):
        if math.isnan(e) and math.isnan(a):
            return []
        if abs(e - a) <= relative * max(abs(e), abs(a)) + absolute:
            return []
        return [f"{where}: {expected!r}, now {actual!r}"]
    return [] if expected == actual else [f"{where}: {expected!r}, now {actual!r}"]


@pytest.fixture(scope="module")
def results():
    return compute(shared=DATA_DIR.is_dir(), images=HAS_CV2)


GOLDEN_CASES = json.loads(GOLDEN.read_text())


@pytest.mark.parametrize("case", sorted(GOLDEN_CASES))
def test_results_are_unchanged(results, case):
    if case not in results:
        pytest.skip(f"case {case} needs OpenCV and ../shared/data ({DATA_DIR})")
    loose = {"relative": LOOSE_RELATIVE, "unpinned": UNPINNED_KEYS} if case in LOOSE_CASES else {}
    assert differences(GOLDEN_CASES[case], results[case], case, **loose) == []


def test_the_comparison_sees_a_change():
    assert differences({"a": [1.0, "x"]}, {"a": [1.0 + 1e-6, "x"]})
    assert differences({"a": "good"}, {"a": "poor"})
    assert not differences({"a": [1.0, None]}, {"a": [1.0 + 1e-12, None]})
    assert differences({"a": 1.0}, {"a": 1.001}, relative=LOOSE_RELATIVE)
    assert not differences({"iterations": 8}, {"iterations": 9}, unpinned=UNPINNED_KEYS)
