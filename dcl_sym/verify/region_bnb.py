"""Region claims decided by branch-and-bound in ball arithmetic, with a certificate.

The claim: W_dot < 0 at every point z of a box B with floor <= W(z) <= c.  A box of the
split tree is *closed* when one of these holds for every point of it, each decided on
enclosures (:mod:`dcl_sym.verify.ball`):

- ``below`` / ``above``: the enclosure of W lies below the floor or above c (the box
  misses the shell);
- ``rate``: the natural enclosure of W_dot lies below 0;
- ``mean-value``: W_dot(m) + sum_i G_i [z_i - m_i] lies below 0, m the box's centre
  and G the enclosure of the AD gradient of W_dot over the box, used only where no
  if_else or sign is undecided on the box (:meth:`BallFunction.evaluate` counts them):
  W_dot is then continuous there, and the form holds through the kinks of fmin, fmax
  and fabs too (G holds every side's gradient).

An open box is split in two along the coordinate with the largest share
|G_i| (hi_i - lo_i) of the mean-value form's width (the enclosure's width chooses the
split), the worst first; a box whose centre is in the shell with W_dot > 0 there, both
proven in balls, *falsifies* the claim at that point.  The search stops when every box
is closed (``proven``), at a rising point (``falsified``), or after ``max_boxes``
evaluations (the effort): the boxes left open say where the effort went.

The certificate (:func:`certificate`) is the split tree (each node's box, each leaf's
reason and bound) with the CasADi function it was decided on, serialized: re-checking
it evaluates each leaf once, far faster than finding it, and needs python-flint and
CasADi alone.
"""

from __future__ import annotations

import heapq
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import ParameterError
from ..fileio import atomic_write_text
from .ball import BallFunction, arb_module, box_balls, lower, upper

__all__ = ["BoxOptions", "branch_and_bound", "certificate", "certificate_files",
           "rate_function", "tree_leaves", "write_certificate"]

#: The certificate's format.
FORMAT = "dcl_sym region certificate 1"


@dataclass(frozen=True)
class BoxOptions:
    """The branch-and-bound's effort.

    Parameters
    ----------
    max_boxes : int
        Boxes evaluated at most, >= 1.
    min_width : float
        Relative to the root box, in (0, 1): a box narrower than this in every
        coordinate is not split again (left open).
    """

    max_boxes: int = 4000
    min_width: float = 1e-6

    def __post_init__(self) -> None:
        if isinstance(self.max_boxes, bool) or not isinstance(self.max_boxes, int) or \
                self.max_boxes < 1:
            raise ParameterError(f"`max_boxes` must be an integer >= 1, got "
                                 f"{self.max_boxes!r}")
        if not (isinstance(self.min_width, (int, float)) and 0 < self.min_width < 1):
            raise ParameterError(f"`min_width` must be in (0, 1), got {self.min_width!r}")


def rate_function(W: ca.SX, W_dot: ca.SX, z: ca.SX) -> ca.Function:
    """z -> (W, W_dot, dW_dot/dz), the function a certificate is decided on."""
    return ca.Function("region_rate", [z], [W, W_dot, ca.jacobian(W_dot, z)], ["z"],
                       ["W", "W_dot", "grad_W_dot"])


def _parts(function: ca.Function) -> tuple[BallFunction, BallFunction]:
    """(z -> (W, W_dot), z -> dW_dot/dz) in balls, from the certificate's function."""
    z = function.sx_in()
    W, W_dot, G = function.call(z)
    return (BallFunction(ca.Function("region_value", z, [W, W_dot])),
            BallFunction(ca.Function("region_gradient", z, [G])))


def _close(parts: tuple[BallFunction, BallFunction], box: np.ndarray, floor: float,
           level: float) -> tuple[str | None, float, np.ndarray | None, list]:
    """(reason or None, the bound it rests on, the coordinates' shares of the
    mean-value form's width, the centre's W, W_dot and z): decide one box."""
    value, gradient = parts
    (W, W_dot), jumps = value.evaluate(box_balls(box))
    if upper(W[0]) < floor:
        return "below", upper(W[0]), None, []
    if lower(W[0]) > level:
        return "above", lower(W[0]), None, []
    if upper(W_dot[0]) < 0:
        return "rate", upper(W_dot[0]), None, []
    centre = [float(v) for v in (box[:, 0] + box[:, 1]) / 2]
    W_m, W_dot_m = value(centre)
    (G,) = gradient(box_balls(box))
    arb = arb_module().arb
    form = W_dot_m[0] + sum((g * (b - arb(m)) for g, b, m in
                             zip(G, box_balls(box), centre, strict=True)), arb(0))
    # the mean-value form holds where W_dot is continuous: no if_else undecided on the box
    if upper(form) < 0 and not jumps:
        return "mean-value", upper(form), None, []
    share = np.array([upper(abs(g)) for g in G]) * (box[:, 1] - box[:, 0])
    if not np.all(np.isfinite(share)) or not np.any(share > 0):
        share = (box[:, 1] - box[:, 0]) / np.maximum(np.abs(box).max(axis=1), 1e-300)
    return None, upper(form), share, [W_m[0], W_dot_m[0], centre]


def branch_and_bound(function: ca.Function, bounds: np.ndarray, floor: float, level: float,
                     options: BoxOptions | None = None) -> dict:
    """Prove W_dot < 0 on {z in bounds : floor <= W(z) <= level}, or find where not.

    Parameters
    ----------
    function : casadi.Function
        z -> (W, W_dot, dW_dot/dz) (:func:`rate_function`), SX.
    bounds : array (d, 2)
        The box [lo, hi] per coordinate of z.
    floor, level : float
        The shell {floor <= W <= level}, 0 <= floor < level.
    options : BoxOptions, optional
        The effort (default: the defaults).

    Returns
    -------
    dict
        ``status`` ("proven", "falsified" or "open": the effort ran out), ``tree`` (the
        split tree: nodes ``{"box", "split": [coordinate, at], "children"}`` and leaves
        ``{"box", "reason", "bound"}``, reason one of below, above, rate, mean-value
        or open), ``boxes`` (evaluated), ``closed`` (leaves per reason), ``open``
        (open leaves), ``open_spread`` (per coordinate, the span of the open boxes),
        ``rising`` (the point z, W and W_dot where falsified, else None).
    """
    options = options or BoxOptions()
    bounds = np.asarray(bounds, dtype=float)
    if bounds.ndim != 2 or bounds.shape[1] != 2 or not np.all(bounds[:, 0] <= bounds[:, 1]):
        raise ParameterError(f"`bounds` must be (d, 2) with lo <= hi, got {bounds.tolist()}")
    if not (0 <= floor < level):
        raise ParameterError(f"the shell needs 0 <= `floor` < `level`, got {floor!r}, "
                             f"{level!r}")
    parts = _parts(function)
    root: dict = {"box": bounds.tolist()}
    widths = bounds[:, 1] - bounds[:, 0]
    queue: list = []  # (-form bound, counter, node, box)
    counter, boxes, rising = 0, 0, None

    def visit(node: dict, box: np.ndarray) -> None:
        nonlocal counter, boxes, rising
        boxes += 1
        reason, bound, share, point = _close(parts, box, floor, level)
        if reason is not None:
            node.update(reason=reason, bound=bound)
            return
        W_m, W_dot_m, centre = point
        if lower(W_m) >= floor and upper(W_m) <= level and lower(W_dot_m) > 0:
            rising = {"z": centre, "W": float(W_m.mid()), "W_dot": float(W_dot_m.mid())}
        node.update(reason="open", bound=bound, share=share.tolist())
        counter += 1
        heapq.heappush(queue, (-bound, counter, node, box))

    visit(root, bounds)
    while queue and rising is None and boxes < options.max_boxes:
        _, _, node, box = heapq.heappop(queue)
        share = np.array(node.pop("share"))
        share[(box[:, 1] - box[:, 0]) <= options.min_width * widths] = 0
        if not np.any(share > 0):
            node["share"] = share.tolist()
            continue
        k = int(np.argmax(share))
        at = float((box[k, 0] + box[k, 1]) / 2)
        node.pop("reason"), node.pop("bound")
        node.update(split=[k, at], children=[{"box": None}, {"box": None}])
        for child, (lo, hi) in zip(node["children"], ((box[k, 0], at), (at, box[k, 1])),
                                   strict=True):
            part = box.copy()
            part[k] = (lo, hi)
            child["box"] = part.tolist()
            visit(child, part)
    leaves = list(tree_leaves(root))
    for leaf in leaves:
        leaf.pop("share", None)
        if not math.isfinite(leaf["bound"]):  # JSON has no inf
            leaf["bound"] = None
    closed: dict[str, int] = {}
    for leaf in leaves:
        closed[leaf["reason"]] = closed.get(leaf["reason"], 0) + 1
    opened = [np.array(leaf["box"]) for leaf in leaves if leaf["reason"] == "open"]
    spread = ([[float(min(b[k, 0] for b in opened)), float(max(b[k, 1] for b in opened))]
               for k in range(len(bounds))] if opened else None)
    status = "falsified" if rising else "open" if opened else "proven"
    return {"status": status, "tree": root, "boxes": boxes,
            "closed": {k: v for k, v in closed.items() if k != "open"},
            "open": len(opened), "open_spread": spread, "rising": rising,
            "floor": floor, "level": level}


def tree_leaves(node: dict) -> Iterator[dict]:
    """The leaves of a split tree (nodes with ``children`` or without), depth first."""
    if "children" in node:
        for child in node["children"]:
            yield from tree_leaves(child)
    else:
        yield node


def certificate(function: ca.Function, found: dict, claim_id: str) -> dict:
    """The certificate of a branch-and-bound (:func:`branch_and_bound`): the claim, the
    shell, the serialized function and the split tree; JSON-ready."""
    return {"format": FORMAT, "claim": claim_id, "floor": found["floor"],
            "level": found["level"], "status": found["status"],
            "function": function.serialize(), "tree": found["tree"]}


def write_certificate(path: str | Path, cert: dict) -> Path:
    """Write a certificate as JSON, atomically; returns the path."""
    for key in ("format", "claim", "floor", "level", "status", "function", "tree"):
        if key not in cert:
            raise ParameterError(f"a certificate needs `{key}`, got keys {sorted(cert)}")
    return atomic_write_text(path, json.dumps(cert, allow_nan=False) + "\n")


def certificate_files(payload: list[dict], out: str | Path) -> dict[Path, bytes]:
    """Move each claim's certificate out of its ``verify.json`` entry (``numbers``'
    ``certificate``) into ``out/certificate_<id>.json``, the entry keeping the file's
    name; returns the files to write (atomically, with the report: one folder).

    Parameters
    ----------
    payload : list of dict
        The entries of ``verify.json`` (changed in place: a certificate becomes its
        file name relative to ``out``).
    out : path
        The report folder.

    Returns
    -------
    dict
        path -> the certificate's JSON bytes.
    """
    files: dict[Path, bytes] = {}
    for entry in payload:
        numbers = entry.get("numbers") or {}
        cert = numbers.get("certificate")
        if isinstance(cert, dict):
            name = f"certificate_{entry['id']}.json"
            files[Path(out) / name] = (json.dumps(cert, allow_nan=False) + "\n").encode()
            entry["numbers"] = {**numbers, "certificate": name}
    return files
