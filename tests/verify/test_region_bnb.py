"""Branch-and-bound of region claims (dcl_sym.verify.region_bnb): a decreasing
Lyapunov function proven on its shell, a rising one falsified at a point re-checked in
balls, a semidefinite one left open along its zero set; every certificate re-checked by
the independent checker (tests/verify/certificate_check.py), a corrupted one rejected."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

pytest.importorskip("flint", reason="pip install 'python-flint==0.9.0'")

from dcl_sym.errors import ParameterError  # noqa: E402
from dcl_sym.verify.region_bnb import (  # noqa: E402
    BoxOptions,
    branch_and_bound,
    certificate,
    certificate_files,
    rate_function,
    write_certificate,
)
from tests.verify.certificate_check import check  # noqa: E402

z = ca.SX.sym("z", 2)
x, y = z[0], z[1]
W = x ** 2 + y ** 2
BOX = np.array([[-2.0, 2.0], [-2.0, 2.0]])


def _rate(x_dot, y_dot) -> ca.Function:
    return rate_function(W, ca.jacobian(W, z) @ ca.vertcat(x_dot, y_dot), z)


#: Decreasing: smooth (tanh), and with a saturation (the kinks of fmin/fmax, if_else).
DECREASING = _rate(-x + 0.5 * y, -0.5 * x - y - 0.3 * ca.tanh(y))
SATURATED = _rate(-ca.fmin(ca.fmax(2 * x, -1.0), 1.0) + 0.2 * y,
                  -0.2 * x - ca.if_else(y > 0, y, 0.5 * y))
RISING = _rate(0.5 * x, -y)
SEMIDEFINITE = _rate(-x + y, x - y)  # W_dot = -2 (x - y)^2: zero on x = y


@pytest.mark.parametrize("function", [DECREASING, SATURATED], ids=["smooth", "saturated"])
def test_a_decreasing_function_is_proven_on_its_shell_and_the_certificate_rechecks(
        function, tmp_path):
    found = branch_and_bound(function, BOX, 0.01, 1.0, BoxOptions(max_boxes=3000))
    assert found["status"] == "proven" and found["open"] == 0 and found["rising"] is None
    assert found["closed"].get("mean-value", 0) + found["closed"].get("rate", 0) > 0
    path = write_certificate(tmp_path / "cert.json", certificate(function, found, "toy"))
    rechecked = check(path.read_text(), BOX.tolist())
    assert rechecked["proven"] and sum(rechecked["leaves"].values()) == sum(
        found["closed"].values())


def test_a_rising_function_is_falsified_at_a_point_in_the_shell():
    found = branch_and_bound(RISING, BOX, 0.01, 1.0)
    assert found["status"] == "falsified"
    zx, zy = found["rising"]["z"]
    assert 0.01 <= zx ** 2 + zy ** 2 <= 1.0 and zx ** 2 - 2 * zy ** 2 > 0
    assert found["rising"]["W_dot"] == pytest.approx(zx ** 2 - 2 * zy ** 2)


def test_a_semidefinite_function_is_left_open_along_its_zero_set():
    found = branch_and_bound(SEMIDEFINITE, BOX, 0.01, 1.0, BoxOptions(max_boxes=400))
    assert found["status"] == "open" and found["open"] > 0
    cert = certificate(SEMIDEFINITE, found, "toy")
    # no closed box meets the diagonal x = y inside the shell, where W_dot = 0, and the
    # open ones gather about it (a uniform box's centres average |x - y| = 4/3)
    stack, opened = [cert["tree"]], []
    while stack:
        node = stack.pop()
        stack.extend(node.get("children", []))
        box = np.array(node["box"])
        on_diagonal = box[0, 0] <= box[1, 1] and box[1, 0] <= box[0, 1] and (
            2 * max(abs(box[:, 0]).max(), abs(box[:, 1]).max()) ** 2 >= 0.01)
        if node.get("reason") == "open":
            opened.append(box.mean(axis=1))
        elif "children" not in node and on_diagonal:
            assert node["reason"] in ("below", "above"), node
    assert np.mean([abs(c[0] - c[1]) for c in opened]) < 0.3
    rechecked = check(json.dumps(cert))
    assert not rechecked["proven"] and rechecked["open"] == found["open"]


def test_a_corrupted_certificate_is_rejected():
    found = branch_and_bound(DECREASING, BOX, 0.01, 1.0, BoxOptions(max_boxes=3000))
    cert = certificate(DECREASING, found, "toy")
    text = json.dumps(cert)
    # a leaf's reason changed: a box in the shell claimed below the floor
    tampered = json.loads(text)
    node = tampered["tree"]
    while "children" in node:
        node = node["children"][0]
    node["reason"] = "below" if node["reason"] != "below" else "above"
    with pytest.raises(ValueError, match="does not hold"):
        check(json.dumps(tampered))
    # a split that leaves a gap: the leaves no longer cover the root box
    gap = json.loads(text)
    gap["tree"]["children"][1]["box"][gap["tree"]["split"][0]][0] += 0.01
    with pytest.raises(ValueError, match="do not split it"):
        check(json.dumps(gap))
    # a level raised after the fact: the boxes "above" it no longer are
    raised = json.loads(text)
    raised["level"] = 4.0
    with pytest.raises(ValueError, match="does not hold"):
        check(json.dumps(raised))
    # another function: the rising one
    swapped = json.loads(text)
    swapped["function"] = RISING.serialize()
    with pytest.raises(ValueError, match="does not hold"):
        check(json.dumps(swapped))


def test_bad_requests_are_refused_naming_the_parameter(tmp_path):
    with pytest.raises(ParameterError, match="`max_boxes` must be an integer >= 1, got 0"):
        BoxOptions(max_boxes=0)
    with pytest.raises(ParameterError, match="0 <= `floor` < `level`"):
        branch_and_bound(DECREASING, BOX, 1.0, 0.5)
    with pytest.raises(ParameterError, match="`bounds` must be"):
        branch_and_bound(DECREASING, np.array([[1.0, -1.0], [0.0, 1.0]]), 0.0, 1.0)
    with pytest.raises(ParameterError, match="a certificate needs `claim`"):
        write_certificate(tmp_path / "c.json", {"format": "x"})


def test_a_claim_s_certificate_moves_out_of_its_report_entry_into_its_own_file(tmp_path):
    found = branch_and_bound(DECREASING, BOX, 0.01, 1.0, BoxOptions(max_boxes=3000))
    payload = [{"id": "toy", "numbers": {"level": 1.0,
                                        "certificate": certificate(DECREASING, found, "toy")}},
               {"id": "eq5", "numbers": None}]
    files = certificate_files(payload, tmp_path)
    assert list(files) == [tmp_path / "certificate_toy.json"]
    assert payload[0]["numbers"] == {"level": 1.0, "certificate": "certificate_toy.json"}
    assert check(files[tmp_path / "certificate_toy.json"].decode())["proven"]


def test_the_mean_value_form_is_not_used_across_a_jump():
    # W_dot = -1 left of x = 0.7 and +1 right of it: its AD gradient is 0 on both sides,
    # so at the root box's centre (x = 0.66) the mean-value form would read -1 and close
    # the box; the jump keeps it open, and the rising side is found
    jumping = rate_function(W, ca.if_else(x < 0.7, -1.0, 1.0), z)
    found = branch_and_bound(jumping, np.array([[0.6, 0.72], [-0.01, 0.01]]), 0.01, 1.0)
    assert found["status"] == "falsified" and found["rising"]["z"][0] > 0.7
    # and the checker refuses a mean-value leaf across the jump
    leaf = {"box": [[0.6, 0.72], [-0.01, 0.01]], "reason": "mean-value"}
    tree = {"format": "dcl_sym region certificate 1", "claim": "toy", "floor": 0.01,
            "level": 1.0, "status": "proven", "function": jumping.serialize(), "tree": leaf}
    with pytest.raises(ValueError, match="does not hold"):
        check(json.dumps(tree))
