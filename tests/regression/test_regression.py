"""Results pinned: what ``solve``, ``extract`` and ``experiment`` print or write stays where it was.

``golden.json`` holds each case's digest (:mod:`digest`: estimates pinned to a thousandth of their standard
errors, other numbers to 1e-4 relative, words exactly) and the library versions that wrote it; ``cases.py``
computes the cases and rewrites it. A difference here is a change of behaviour: find it, or, when it is
intended, rewrite the golden file and say why in the commit. The digests pass on another numpy, scipy, BLAS
or OpenCV build, whose arithmetic moves the last digits only.
"""

from __future__ import annotations

import json

import pytest

from cases import DATA_DIR, GOLDEN, compute, opencv_version
from digest import Tolerance, differences, digest, masked
from helpers import HAS_CV2

GOLDEN_FILE = json.loads(GOLDEN.read_text())
GOLDEN_CASES = GOLDEN_FILE["cases"]
#: The cases that depend on OpenCV, by the OpenCV version that wrote them.
OPENCV_GOLDEN = GOLDEN_FILE["opencv"]
OPENCV_CASES = sorted({name for block in OPENCV_GOLDEN.values() for name in block["cases"]})


@pytest.fixture(scope="module")
def results():
    return compute(shared=DATA_DIR.is_dir(), images=HAS_CV2)


@pytest.mark.parametrize("case", sorted(GOLDEN_CASES))
def test_results_are_unchanged(results, case):
    found = differences(case, GOLDEN_CASES[case], digest(case, results[case]))
    assert found == [], f"written by {GOLDEN_FILE['environment']}"


@pytest.mark.parametrize("case", OPENCV_CASES)
def test_results_that_depend_on_opencv_are_unchanged(results, case):
    if case not in results:
        pytest.skip(f"case {case} needs OpenCV and ../shared/data ({DATA_DIR})")
    version = opencv_version()
    if version not in OPENCV_GOLDEN:
        pytest.skip(f"case {case} depends on OpenCV's detectors and renderer, pinned for OpenCV "
                    f"{', '.join(sorted(OPENCV_GOLDEN))}, not {version}: python tests/regression/cases.py pins it")
    block = OPENCV_GOLDEN[version]
    found = differences(case, block["cases"][case], digest(case, results[case]))
    assert found == [], f"written by {block['environment']}"


def test_the_comparison_sees_a_change():
    case = GOLDEN_CASES["rich-refined-robot"]
    moved = json.loads(json.dumps(case))
    std = case["result"]["std_errors"]["fu"]
    moved["result"]["estimates"]["fu"] += 0.01 * std
    assert differences("rich-refined-robot", case, moved)
    moved["result"]["estimates"]["fu"] = case["result"]["estimates"]["fu"] + 1e-5 * std  # arithmetic noise
    assert not differences("rich-refined-robot", case, moved)
    turned = json.loads(json.dumps(case))
    turned["result"]["estimates"]["rotation_deg"][2] += 0.01 * case["result"]["std_errors"]["rotation_z_deg"]
    assert differences("rich-refined-robot", case, turned)
    judged = json.loads(json.dumps(case))
    judged["result"]["verdict"] = "poor"
    assert differences("rich-refined-robot", case, judged)
    assert differences("paper-linear", {"a": [1.0, "x"]}, {"a": [1.001, "x"]})
    assert not differences("paper-linear", {"a": [1.0, None]}, {"a": [1.0 + 1e-12, None]})
    assert not Tolerance("paper-linear").close(1.0, 1.001) and Tolerance("rich-refined-huber").close(1.0, 1.0005)
    assert masked("fu's standard error is 2.19 px (0.27 % of fu)") == "fu's standard error is # px (# % of fu)"
