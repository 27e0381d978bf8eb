"""The site, built once per session: ``make docs`` in small (the notebooks in their
reduced size, cached in ``build/docs/jupyter_cache_reduced``), from data the code makes
here in seconds (a few claims verified, one comparison run); ``bench.json`` is left out,
so the page that needs it shows the command that writes it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: The claims verified for the site's table: one of each of three statuses.
CLAIM_IDS = ("eq5", "thm1", "eq13")


def _site_data(folder: Path) -> Path:
    from dcl_sym import VerifyOptions, all_claims, run_comparison, verify_claim, write_reports

    opts = VerifyOptions(samples=100, starts=1, exact=False)
    results = [verify_claim(claim, opts) for claim in all_claims() if claim.id in CLAIM_IDS]
    write_reports(results, folder, elapsed=0.0)
    run_comparison(["kanayama_ct"], ["circle"], out=folder / "compare")
    return folder


def sphinx_build(out: Path, env: dict, quiet: bool = True) -> subprocess.CompletedProcess:
    """``make docs`` into ``out`` (its html/ and doctrees/), warnings as errors."""
    return subprocess.run([sys.executable, "-m", "sphinx", *(["-q"] if quiet else []), "-W",
                           "--keep-going", "-b", "html", "-d", str(out / "doctrees"),
                           str(ROOT / "docs"), str(out / "html")],
                          capture_output=True, text=True, env=env, cwd=ROOT)


@pytest.fixture(scope="session")
def site_env(tmp_path_factory) -> dict:
    """The environment of the site's build: reduced studies, the data made here."""
    pytest.importorskip("sphinx", reason="needs the docs extra: pip install -e '.[docs]'")
    work = tmp_path_factory.mktemp("site_data")
    return {**os.environ, "DCL_SYM_SMALL": "1",
            "DCL_SYM_DOCS_DATA": str(_site_data(work / "data")),
            "DCL_SYM_WORK": str(work / "notebooks")}


@pytest.fixture(scope="session")
def site(tmp_path_factory, site_env) -> Path:
    """The built site's html folder."""
    out = tmp_path_factory.mktemp("site")
    proc = sphinx_build(out, site_env)
    warnings = [line for line in proc.stderr.splitlines() if "[IPKernelApp]" not in line]
    assert proc.returncode == 0, "the docs build failed:\n" + "\n".join(warnings[-60:])
    return out / "html"
