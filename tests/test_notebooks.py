"""The notebooks: listed on the docs' studies page, committed without outputs, and run
end to end by ``make notebooks`` (``notebooks/execute.py``).  Every notebook is executed,
in its reduced size, by the docs build that ``tests/docs`` makes once per session (the
studies pages, each checked there to hold a figure); here the executor runs the first."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9]*.ipynb"))
STUDIES = ROOT / "docs" / "studies"


def _listed_in_the_docs() -> list[str]:
    """The notebooks the studies page lists (``N. {doc}`NN_name <NN_name>` — ...``)."""
    return re.findall(r"^\d+\. \{doc\}`(\d\d_\w+) <", (STUDIES / "index.md").read_text(),
                      flags=re.MULTILINE)


def test_the_docs_list_every_notebook_committed_without_outputs():
    assert NOTEBOOKS
    assert sorted(_listed_in_the_docs()) == [path.stem for path in NOTEBOOKS]
    for path in NOTEBOOKS:
        link = STUDIES / path.name
        assert link.is_symlink() and link.resolve() == path.resolve(), f"docs: {link}"
        cells = json.loads(path.read_text())["cells"]
        assert all(not c.get("outputs") for c in cells if c["cell_type"] == "code"), path.name


@pytest.mark.slow
def test_make_notebooks_executes_a_notebook(tmp_path):
    path = NOTEBOOKS[0]
    proc = subprocess.run([sys.executable, str(ROOT / "notebooks" / "execute.py"), "--small",
                           "--out", str(tmp_path), str(path)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    executed = json.loads((tmp_path / path.name).read_text())
    images = [o for c in executed["cells"] for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert images, "a notebook without a plot"
