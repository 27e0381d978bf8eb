import shutil
import subprocess
import sys
import textwrap

import pytest

from dcl_sym.codegen.build import METRICS_SOURCES, compile_sources, load_library
from dcl_sym.errors import LibraryError
from tests.conftest import ROOT

#: A process that loads the metrics' library, calls it, truncates the cached file in
#: place (as a disk or a user would, under a running sweep) and calls it again.
_TRUNCATED_UNDER_A_RUN = textwrap.dedent("""
    import sys
    import numpy as np
    from dcl_sym.codegen.build import METRICS_SOURCES, compile_sources
    from dcl_sym.sim.metrics import _L, _library, _p

    built = compile_sources("dcl_metrics", METRICS_SOURCES, sys.argv[1])
    lib = _library(str(built))
    t, tau = np.linspace(0.0, 1.0, 11), np.ones((11, 2))
    before = lib.dcl_control_effort(_L(11), _p(t), _p(tau))
    with open(built, "r+b") as fh:
        fh.truncate(0)
    after = lib.dcl_control_effort(_L(11), _p(t), _p(tau))
    print(before, after)
""")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The metrics' library, built once."""
    return compile_sources("dcl_metrics", METRICS_SOURCES, tmp_path_factory.mktemp("cache"))


def _copy(built, folder):
    """A copy of the cached library and its recorded hash in ``folder``."""
    for path in (built, built.with_name(built.name + ".sha256")):
        shutil.copy(path, folder / path.name)
    return folder / built.name


def test_a_library_truncated_while_it_runs_is_not_a_bus_error(built, tmp_path):
    _copy(built, tmp_path)  # the process finds it built, and damages its own copy
    proc = subprocess.run([sys.executable, "-c", _TRUNCATED_UNDER_A_RUN, str(tmp_path)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, (proc.returncode, proc.stderr)  # -7: SIGBUS
    before, after = map(float, proc.stdout.split())
    assert before == after == 2.0
    # the private copy it runs from is gone from the folder once loaded
    assert not list(tmp_path.glob(".dcl_sym-loaded-*"))


def test_a_library_changed_since_it_was_built_is_refused_before_it_is_loaded(built,
                                                                              tmp_path):
    changed = _copy(built, tmp_path)
    data = bytearray(changed.read_bytes())
    data[-1] ^= 0xFF
    changed.write_bytes(bytes(data))
    with pytest.raises(LibraryError, match="changed since it was built"):
        load_library(changed)
