"""The comparison's controllers tuned by requirements (``dcl-sym compare --tuned-by``).

Every compared controller is tuned by :func:`dcl_sym.studies.tune.tune_design` with the
same ``[requirements]``, ``[uncertainty]`` and ``[tuning]`` budget: those of one scenario
file (``--tuned-by SCENARIO.toml``, with ``section.key=value`` settings on top, e.g. a
reduced ``tuning.candidates``).  A controller whose tuning meets them runs on that
scenario with its tuned gains (the rows of gains ``tuned-by``); one whose tuning is
infeasible is a row of status ``infeasible`` whose note names the binding requirement and
the best value any candidate reached (:class:`dcl_sym.studies.tune_spec.TuningInfeasible`).

A tuning takes minutes, so each is kept: the tuned scenario in ``DIR/<name>.toml``
(``dcl-sym tune``'s file, which ``simulate``, ``verify`` and ``firmware`` take) and the
outcome in ``DIR/tuned_by.json``, keyed by a hash of the tuning problem (the scenario
switched to the controller with every setting applied, the three sections in full).  A
rerun with the same problem reuses them; any change of the scenario, a requirement or the
budget tunes again.  This is not ``--tuned`` (:mod:`dcl_sym.studies.tuning`): that one draws random
candidates on the paper's scenario against an RMS-error cost, with no requirements.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path

from ..controllers import CONTROLLERS
from ..errors import ScenarioError
from ..fileio import atomic_write_text
from ..sim.scenario_toml import load_scenario
from .tune import TuneProblem, load_problem, tune_design, write_tuned
from .tune_spec import TuningInfeasible
from .tuning import kept_tunings

__all__ = ["GAINS_LABEL", "problem_key", "tuned_by", "tuning_problems"]

#: The ``gains`` label of a controller's row at the gains tuned by requirements.
GAINS_LABEL = "tuned-by"
#: The file of the outcomes, in the tunings' folder.
INDEX = "tuned_by.json"


def problem_key(problem: TuneProblem) -> str:
    """The hash of a tuning problem: its scenario (switched to the controller, at the
    gains tuning starts from, every setting applied) and its three sections in full."""
    text = json.dumps({"scenario": problem.scenario.as_toml_dict(),
                       "tables": problem.tables}, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _kept(entry, key: str, folder: Path) -> dict | None:
    """The kept outcome with its gains (read from its tuned file), or None to tune."""
    if not isinstance(entry, dict) or entry.get("key") != key:
        return None
    if entry.get("status") == "infeasible":
        return entry
    path = folder / str(entry.get("file", ""))
    if entry.get("status") != "tuned" or not path.is_file():
        return None
    return {**entry, "gains": asdict(load_scenario(path).gains)}


def _tune_one(simulator, problem: TuneProblem, path: Path, key: str,
              log: Callable[[str], None]) -> dict:
    name = problem.scenario.controller
    try:
        result = tune_design(simulator, problem, log=lambda line: log(f"  {name}: {line}"))
    except TuningInfeasible as err:
        log(f"  {name}: infeasible: binding {err.binding}")
        return {"key": key, "status": "infeasible", "binding": err.binding,
                "best": err.best, "message": str(err)}
    write_tuned(path, result, problem)
    own = result.own_plant
    log(f"  {name}: tuned in {result.seconds:.0f} s: RMS position error "
        f"{own['rms_position_error'] * 1e3:.4g} mm, at the limit "
        f"{100 * own['limit_fraction']:.3g} % ({path})")
    return {"key": key, "status": "tuned", "file": path.name, "seconds": result.seconds,
            "gains": asdict(result.scenario.gains)}


def tuning_problems(config: str | Path, controllers: Sequence[str],
                    settings: Sequence[str] = ()) -> dict[str, TuneProblem | None]:
    """Each controller's tuning problem by the requirements of ``config`` (None for one
    that declares no gain bounds), all made and checked before any run.

    Parameters
    ----------
    config : path
        The scenario file whose ``[requirements]``, ``[uncertainty]`` and ``[tuning]``
        every controller is tuned by.
    controllers : sequence of str
        Names of :data:`dcl_sym.controllers.CONTROLLERS`.
    settings : sequence of str
        ``section.key=value`` settings on top of ``config`` (the tune sections' too).

    Returns
    -------
    dict
        Controller name -> :class:`dcl_sym.studies.tune.TuneProblem` or None.

    Raises
    ------
    ScenarioError
        A bad scenario, requirement, range, budget or setting, or no controller with
        gain bounds.
    """
    problems = {name: load_problem(config, name, list(settings))
                if CONTROLLERS[name].gain_bounds else None for name in controllers}
    if not any(problems.values()):
        raise ScenarioError(f"none of the controllers {', '.join(controllers)} declares "
                            "gain bounds (`gain_bounds`): nothing to tune by requirements")
    return problems


def tuned_by(simulator, problems: dict[str, TuneProblem | None], folder: str | Path,
             log: Callable[[str], None] = lambda _: None) -> dict[str, dict]:
    """Tune each controller of ``problems`` (:func:`tuning_problems`), or take its kept
    outcome from ``folder`` (see the module doc).

    Parameters
    ----------
    simulator : Simulator
        Runs the tunings' candidates (its compiled-library cache).
    problems : dict
        Controller name -> its problem, or None (no gain bounds).
    folder : path
        Where the tuned scenarios and ``tuned_by.json`` are kept.
    log : callable
        Called with a line of progress text.

    Returns
    -------
    dict
        By controller its outcome: ``status`` "tuned" with its ``gains`` (dict of
        values) and ``file``; "infeasible" with ``binding`` (the requirement's key),
        ``best`` (the best value reached, in the requirement's unit) and ``message``; or
        "untunable" (no gain bounds) with ``message``.
    """
    folder = Path(folder)
    index = folder / INDEX
    kept = kept_tunings(index, log)
    outcomes = {}
    for k, (name, problem) in enumerate(problems.items(), 1):
        if problem is None:
            outcomes[name] = {"status": "untunable", "message": f"controller `{name}` "
                              "declares no gain bounds (`gain_bounds`): nothing to tune"}
            continue
        key = problem_key(problem)
        found = _kept(kept.get(name), key, folder)
        if found is not None:
            log(f"tuned by requirements {k}/{len(problems)}: {name}: {found['status']}, "
                f"kept from {index}")
            outcomes[name] = found
            continue
        log(f"tuned by requirements {k}/{len(problems)}: {name} "
            f"({problem.budget.candidates} candidates, {len(problem.plants)} plants)")
        found = _tune_one(simulator, problem, folder / f"{name}.toml", key, log)
        outcomes[name] = found
        kept[name] = {k: v for k, v in found.items() if k != "gains"}
        atomic_write_text(index, json.dumps({"controllers": kept}, indent=2,
                                            sort_keys=True) + "\n")
    return outcomes
