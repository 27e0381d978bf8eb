"""The Examples section of every public function and class (``dcl_sym.__all__`` and the
controller descriptor) exists and runs as a doctest: the examples the API reference shows
are the ones this suite checks."""

from __future__ import annotations

import doctest
import inspect
import tempfile

import pytest

import dcl_sym
from dcl_sym.controllers import Controller, Laws
from tests.conftest import BUILD_CACHE
from tests.test_init import _public_api, _sections

#: The public objects documented with examples, by the name the reference shows.
OBJECTS = {**{name: getattr(dcl_sym, name) for name in _public_api()},
           "Controller": Controller, "Laws": Laws}
#: Examples that run a whole study (every claim of the verifier, a tuning): seconds,
#: not less.
SLOW = {"run", "tune_design", "write_tuned"}


def test_every_public_function_and_class_is_covered():
    assert {"Scenario", "Simulator", "run_sweep", "FirmwareController", "Controller"} <= set(
        OBJECTS)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n
                                  for n in OBJECTS])
def test_examples_run(name, tmp_path, monkeypatch):
    obj = OBJECTS[name]
    assert "Examples" in _sections(inspect.getdoc(obj)), (
        f"`{name}` has no numpydoc 'Examples\\n--------' section")
    tests = doctest.DocTestFinder(recurse=False).find(obj, name, globs={})
    assert len(tests) == 1 and tests[0].examples, f"`{name}`: no `>>>` example"
    # what the examples write (tempfile.mkdtemp(), relative paths) lands in tmp_path, but
    # for the compiled libraries: its build/cache, the package's default, is the session's
    # (each library compiled once for the whole suite, as a user's examples share theirs)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.chdir(tmp_path)
    BUILD_CACHE.mkdir(parents=True, exist_ok=True)
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "cache").symlink_to(BUILD_CACHE, target_is_directory=True)
    if name == "run":
        # every claim kind, but one margin claim and no region search: the full run is
        # tests/test_cli.py's (test_verify_prints_the_table_and_writes_the_report)
        from dcl_sym.verify import report as verify_report

        margins = verify_report.margin_claims()[:1]
        monkeypatch.setattr(verify_report, "margin_claims", lambda: margins)
        monkeypatch.setattr(verify_report, "region_claims", lambda: [])
    report: list[str] = []
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    runner.run(tests[0], out=report.append)
    assert runner.failures == 0, "".join(report)
