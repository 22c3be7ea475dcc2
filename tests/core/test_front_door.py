"""The public front door: its doctested examples run, and it names the library's main types."""

from __future__ import annotations

import doctest

import selfcal


def test_the_examples_of_the_front_door_run():
    failures, tried = doctest.testmod(selfcal, optionflags=doctest.ELLIPSIS)
    assert tried >= 8 and failures == 0


def test_the_front_door_exports_what_a_user_needs():
    for name in ("load_session", "calibrate", "Calibration", "Session", "Station", "Intrinsics", "RefineOptions",
                 "InputError", "DegenerateError", "SelfcalError", "result_to_dict", "save_result", "load_result",
                 "__version__"):
        assert hasattr(selfcal, name), name
    assert set(selfcal.__all__) <= set(dir(selfcal))


def test_the_examples_of_the_planner_run():
    import selfcal.planning

    failures, tried = doctest.testmod(selfcal.planning, optionflags=doctest.ELLIPSIS)
    assert tried >= 5 and failures == 0


def test_the_examples_of_the_exports_run():
    import selfcal.exports

    failures, tried = doctest.testmod(selfcal.exports, optionflags=doctest.ELLIPSIS)
    assert tried >= 2 and failures == 0


def test_the_examples_of_the_noise_and_the_records_run():
    import selfcal.noise
    import selfcal.records

    for module in (selfcal.noise, selfcal.records):
        failures, tried = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert tried >= 3 and failures == 0, module.__name__


def test_the_version_has_one_source():
    from importlib.metadata import version

    assert selfcal.__version__ == version("selfcal")
