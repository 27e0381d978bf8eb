"""The MISRA C:2012 record of the shipped firmware step: cppcheck's misra addon on
paper_robust's f32 source finds exactly the deviations the firmware guide records, rule
by rule and count by count (a new finding, or a fixed one left in the table, fails)."""

import re
import shutil
import subprocess
from collections import Counter

import pytest

from tests.conftest import ROOT

FIRMWARE = ROOT / "generated" / "firmware"
GUIDE = ROOT / "docs" / "guide" / "firmware.md"
CPPCHECK = shutil.which("cppcheck")


def _recorded() -> Counter:
    """Rule -> findings, from the deviation table of the guide (rows `| 12.1 | 41 | ...`)."""
    section = GUIDE.read_text().split("## MISRA C:2012 record", 1)[1].split("\n## ", 1)[0]
    return Counter({rule: int(count) for rule, count in
                    re.findall(r"^\| (\d+\.\d+) \| (\d+) \|", section, re.MULTILINE)})


@pytest.mark.skipif(CPPCHECK is None, reason="needs cppcheck: apt-get install cppcheck")
def test_the_misra_findings_are_the_recorded_deviations(tmp_path):
    proc = subprocess.run([CPPCHECK, "--addon=misra", "--std=c99", "-q",
                           f"--cppcheck-build-dir={tmp_path}", f"-I{FIRMWARE}",
                           str(FIRMWARE / "dcl_paper_robust_f32.c")],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    found = Counter(re.findall(r"\[misra-c2012-(\d+\.\d+)\]", proc.stderr))
    assert found, proc.stderr  # the addon ran
    assert found == _recorded()
