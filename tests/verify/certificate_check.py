"""An independent checker of region certificates (dcl_sym.verify.region_bnb): it reads
the certificate's JSON, rebuilds its CasADi function and re-evaluates every leaf of the
split tree in its own ball arithmetic (python-flint and CasADi only; nothing of the
toolkit's evaluator or of its branch-and-bound is used), and checks that the children
of every node split it exactly, so that the closed leaves cover the root box."""

from __future__ import annotations

import json
from fractions import Fraction

import casadi as ca
import flint
from flint import arb

FORMAT = "dcl_sym region certificate 1"
_UNDECIDED = arb(0.5, 0.5)


def _hull(lo: float, hi: float) -> arb:
    return arb(lo).union(arb(hi))


def _truth(surely: bool, surely_not: bool) -> arb:
    return arb(1) if surely else arb(0) if surely_not else _UNDECIDED


def _ends_min(x: arb, y: arb) -> arb:
    if x <= y:
        return x
    if y <= x:
        return y
    low = x.lower() if x.lower() <= y.lower() else y.lower()
    high = x.upper() if x.upper() <= y.upper() else y.upper()
    return low.union(high)


def _abs(x: arb) -> arb:
    if x >= 0:
        return x
    if x <= 0:
        return -x
    high = -x.lower() if -x.lower() >= x.upper() else x.upper()
    return arb(0).union(high)


def _square(x: arb) -> arb:
    m = _abs(x)  # then from its ends: m^2 is monotone
    low, high = m.lower(), m.upper()
    return (low * low).union(high * high)


def _power(x: arb, y: arb) -> arb:
    if not (y.is_exact() and y.is_integer()):
        return (y * x.log()).exp() if x > 0 else arb("nan")
    k = int(y.unique_fmpz())
    if k == 2:
        return _square(x)
    if x.contains(0):
        result = arb(1)
        for _ in range(abs(k)):
            result = result * x
        return result if k >= 0 else 1 / result
    return x ** k


def _from_ends(name: str):
    """An increasing function of a ball from its ends (Arb's own bound the derivative
    over a wide ball: tanh of [-1.7, 1.7] is [-29, 29] there)."""
    def enclose(x: arb) -> arb:
        if x.is_exact() or not x.is_finite():
            return getattr(x, name)()
        return getattr(x.lower(), name)().union(getattr(x.upper(), name)())
    return enclose


_OPS = {
    ca.OP_ADD: lambda x, y: x + y, ca.OP_SUB: lambda x, y: x - y,
    ca.OP_MUL: lambda x, y: x * y, ca.OP_DIV: lambda x, y: x / y,
    ca.OP_NEG: lambda x: -x, ca.OP_SQ: _square,
    ca.OP_TWICE: lambda x: x + x, ca.OP_INV: lambda x: 1 / x,
    ca.OP_SQRT: _from_ends("sqrt"), ca.OP_POW: _power, ca.OP_CONSTPOW: _power,
    ca.OP_SIN: lambda x: x.sin(), ca.OP_COS: lambda x: x.cos(), ca.OP_TAN: lambda x: x.tan(),
    ca.OP_ATAN: _from_ends("atan"), ca.OP_ATAN2: lambda y, x: arb.atan2(y, x),
    ca.OP_TANH: _from_ends("tanh"), ca.OP_EXP: _from_ends("exp"), ca.OP_LOG: _from_ends("log"),
    ca.OP_FABS: _abs, ca.OP_SIGN: lambda x: x.sgn(), ca.OP_FMIN: _ends_min,
    ca.OP_FMAX: lambda x, y: -_ends_min(-x, -y),
    ca.OP_LT: lambda x, y: _truth(x < y, x >= y), ca.OP_LE: lambda x, y: _truth(x <= y, x > y),
    # arb: == holds for two equal exact balls, != for disjoint ones
    ca.OP_EQ: lambda x, y: _truth(x == y, x != y), ca.OP_NE: lambda x, y: _truth(x != y, x == y),
    ca.OP_NOT: lambda x: _truth(x == 0, not x.contains(0)),
    ca.OP_AND: lambda x, y: _truth(not x.contains(0) and not y.contains(0),
                                   x == 0 or y == 0),
    ca.OP_OR: lambda x, y: _truth(not x.contains(0) or not y.contains(0), x == 0 and y == 0),
}


def evaluate(f: ca.Function, z: list[arb]) -> tuple[list[list[arb]], int]:
    """The outputs of the one-input SX function f at the balls z (dense, column-major),
    and how many if_else or sign are undecided (where f may jump).  if_else_zero(c, x)
    with an undecided c is x or 0; the sum of such a pair on c and not c (CasADi's
    if_else) is x1 or x2."""
    jumps = 0
    work: dict[int, arb] = {}
    tag: dict[int, tuple] = {}  # slot -> ("not", source slot tag) or ("ifz", cond tag, x)
    made: dict[int, int] = {}  # slot -> the instruction that wrote it
    out = [[arb(0)] * f.numel_out(k) for k in range(f.n_out())]
    for k in range(f.n_instructions()):
        op, i, o = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            value = z[i[1]]
        elif op == ca.OP_OUTPUT:
            rows, cols = f.sparsity_out(o[0]).get_triplet()
            out[o[0]][rows[o[1]] + cols[o[1]] * f.size1_out(o[0])] = work[i[0]]
            continue
        elif op == ca.OP_CONST:
            value = arb(f.instruction_constant(k))
        elif op == ca.OP_IF_ELSE_ZERO:
            c, x = work[i[0]], work[i[1]]
            jumps += c.contains(0) and not c == 0
            value = x if not c.contains(0) else arb(0) if c == 0 else x.union(0)
            entry = ("ifz", made.get(i[0]), x, c.contains(0) and not c == 0)
        elif op == ca.OP_ADD and all(tag.get(j, ("",))[0] == "ifz" for j in i):
            (_, c1, x1, open1), (_, c2, x2, open2) = tag[i[0]], tag[i[1]]
            paired = tag.get(("not", c1)) == c2 or tag.get(("not", c2)) == c1
            value = x1.union(x2) if paired and open1 and open2 else work[i[0]] + work[i[1]]
        elif op in _OPS:
            value = _OPS[op](*(work[j] for j in i))
            if op == ca.OP_SIGN:
                jumps += work[i[0]].contains(0) and not work[i[0]] == 0
        else:
            raise ValueError(f"the checker does not enclose operation {op}")
        if op == ca.OP_NOT:
            tag[("not", made.get(i[0]))] = k
        work[o[0]] = value
        made[o[0]] = k
        if op == ca.OP_IF_ELSE_ZERO:
            tag[o[0]] = entry
        else:
            tag.pop(o[0], None)
    return out, jumps


def _leaf_holds(f: ca.Function, leaf: dict, floor: float, level: float) -> bool:
    box = leaf["box"]
    (W, W_dot, G), _ = evaluate(f, [_hull(lo, hi) for lo, hi in box])
    reason = leaf["reason"]
    if reason == "below":
        return W[0] < floor
    if reason == "above":
        return W[0] > level
    if reason == "rate":
        return W_dot[0] < 0
    if reason == "mean-value":
        # only where W_dot cannot jump: no if_else or sign undecided on the box
        z = f.sx_in()
        value = ca.Function("value", z, f.call(z)[:2])
        if evaluate(value, [_hull(lo, hi) for lo, hi in box])[1]:
            return False
        centre = [(lo + hi) / 2 for lo, hi in box]
        (_, W_dot_m, _), _ = evaluate(f, [arb(m) for m in centre])
        form = W_dot_m[0]
        for g, (lo, hi), m in zip(G, box, centre, strict=True):
            form += g * (_hull(lo, hi) - arb(m))
        return form < 0
    return False


def _splits_exactly(node: dict) -> bool:
    k, at = node["split"]
    box, (a, b) = node["box"], (child["box"] for child in node["children"])
    others = all(a[j] == box[j] == b[j] for j in range(len(box)) if j != k)
    return others and a[k] == [box[k][0], at] and b[k] == [at, box[k][1]] and \
        box[k][0] <= at <= box[k][1]


def check(text: str, bounds: list[list[float]] | None = None) -> dict:
    """Re-check a certificate (its JSON text). Returns the leaves re-verified per
    reason, the open leaves, and ``proven`` (every leaf closed and re-verified, the
    root box the one given). Raises ValueError at the first leaf or split that does not
    hold."""
    cert = json.loads(text)
    if cert.get("format") != FORMAT:
        raise ValueError(f"not a region certificate: format {cert.get('format')!r}")
    f = ca.Function.deserialize(cert["function"])
    floor, level = float(cert["floor"]), float(cert["level"])
    if bounds is not None and cert["tree"]["box"] != bounds:
        raise ValueError("the certificate's root box is not the claim's")
    saved, flint.ctx.prec = flint.ctx.prec, 64
    counts: dict[str, int] = {}
    try:
        stack = [cert["tree"]]
        while stack:
            node = stack.pop()
            if "children" in node:
                if not _splits_exactly(node):
                    raise ValueError(f"a node's children do not split it: {node['box']}")
                stack.extend(node["children"])
                continue
            if node["reason"] != "open" and not _leaf_holds(f, node, floor, level):
                raise ValueError(f"leaf {node['box']} does not hold: {node['reason']}")
            counts[node["reason"]] = counts.get(node["reason"], 0) + 1
    finally:
        flint.ctx.prec = saved
    return {"leaves": counts, "open": counts.get("open", 0),
            "proven": counts.get("open", 0) == 0}


def check_rising(f: ca.Function, z: list[float], floor: float) -> dict:
    """Re-check a claimed rising point of a region claim: f is z -> (W, W_dot, load,
    alpha) (dcl_sym.verify.region.search_expressions), z the point (exact doubles).
    Returns ``rising`` (W_dot > 0 and W >= floor, both surely), ``W`` (an upper bound)
    and ``saturating`` (a wheel surely beyond its limit, or the integrators surely held
    below their law's rates)."""
    saved, flint.ctx.prec = flint.ctx.prec, 64
    try:
        (W, W_dot, load, alpha), _ = evaluate(f, [arb(v) for v in z])
    finally:
        flint.ctx.prec = saved
    return {"rising": bool(W_dot[0] > 0 and W[0] >= floor), "W": float(W[0].upper()),
            "saturating": bool(load[0] > 1 or alpha[0] < 1)}


LEVEL_FORMAT = "dcl_sym region level certificate 1"


def _one_input(f: ca.Function) -> ca.Function:
    ins = f.sx_in()
    return ca.Function(f"{f.name()}_flat", [ca.vertcat(*ins)], f.call(ins))


def _quadratic_leaf(Q: ca.Function, box: list[list[float]], g: float, bound: float) -> bool:
    """Q (vec Q, d vec Q / df) < -bound I on the box: centre matrix C and radius D from
    the narrower of the natural and the mean-value enclosure of each entry, ||D||_2 <=
    the least of its Frobenius norm and largest row sum, then a Cholesky of -C - (r +
    bound) I in balls."""
    if not bound > 0:
        return False
    centre = [(lo + hi) / 2 for lo, hi in box]
    (natural, J), _ = evaluate(Q, [_hull(lo, hi) for lo, hi in box] + [arb(g)])
    (at_centre, _), _ = evaluate(Q, [arb(m) for m in centre] + [arb(g)])
    n = round(len(natural) ** 0.5)
    C = [[arb(0)] * n for _ in range(n)]
    frobenius, rows = arb(0), [arb(0)] * n
    for k in range(n * n):
        form = at_centre[k]
        for j, ((lo, hi), m) in enumerate(zip(box, centre, strict=True)):
            form += J[k + n * n * j] * (_hull(lo, hi) - arb(m))
        low = natural[k].lower() if natural[k].lower() >= form.lower() else form.lower()
        high = natural[k].upper() if natural[k].upper() <= form.upper() else form.upper()
        mid = arb(float((low + high) / 2))
        gap = (high - mid).union(mid - low)
        C[k % n][k // n] = mid
        frobenius += gap * gap
        rows[k % n] += gap
    r = frobenius.sqrt()
    for row in rows:
        r = row if row.upper() < r.upper() else r
    shift = r + arb(bound)
    A = [[-C[i][j] - (shift if i == j else 0) for j in range(n)] for i in range(n)]
    L = [[arb(0)] * n for _ in range(n)]
    for j in range(n):
        pivot = A[j][j]
        for k in range(j):
            pivot -= L[j][k] * L[j][k]
        if not pivot > 0:
            return False
        L[j][j] = pivot.sqrt()
        for i in range(j + 1, n):
            value = A[i][j]
            for k in range(j):
                value -= L[i][k] * L[j][k]
            L[i][j] = value / L[j][j]
    return True


def check_level(text: str, span: float | None = None) -> dict:
    """Re-check a level certificate (dcl_sym.verify.region_level): g <= tanh(kappa s) /
    (kappa s) at s = sqrt(2 c / w); V1 > c on every face of the root box's first three
    coordinates; omega_c and v_r inside its last two over every sub-interval of [0,
    span]; every node split exactly by its children and every leaf negative definite
    with its bound.  Returns the leaves, the least bound and the level; raises ValueError
    at the first thing that does not hold."""
    cert = json.loads(text)
    if cert.get("format") != LEVEL_FORMAT:
        raise ValueError(f"not a level certificate: format {cert.get('format')!r}")
    if span is not None and cert["span"] != span:
        raise ValueError(f"the certificate's period {cert['span']} is not the claim's {span}")
    functions = {k: _one_input(ca.Function.deserialize(v))
                 for k, v in cert["functions"].items()}
    c, g = float(cert["level"]), float(cert["g"])
    root = cert["tree"]["box"]
    leaves, stack = [], [cert["tree"]]  # first the tree: every node split in two exactly
    while stack:
        node = stack.pop()
        if "children" not in node:
            leaves.append(node)
        elif len(node["children"]) != 2 or not _splits_exactly(node):
            raise ValueError(f"a node's children do not split it: {node['box']}")
        else:
            stack.extend(node["children"])
    saved, flint.ctx.prec = flint.ctx.prec, 64
    try:
        x = arb(cert["kappa"]) * (2 * arb(c) / arb(cert["w"])).sqrt()
        if not arb(g) <= x.tanh() / x:  # tanh(x)/x: Arb's own, x a narrow ball
            raise ValueError(f"g = {g} is not below tanh(kappa s)/(kappa s) at the level")
        for j in range(3):
            for side in (0, 1):
                face = [list(root[k]) for k in range(3)]
                face[j] = [root[j][side], root[j][side]]
                (V1,), _ = evaluate(functions["part"], [_hull(lo, hi) for lo, hi in face])
                if not V1[0] > c:
                    raise ValueError(f"V1 is not above the level on the face {j}, {side}")
        times = int(cert["times"])
        for k in range(times):
            t = _hull(cert["span"] * k / times, cert["span"] * (k + 1) / times)
            (values,), _ = evaluate(functions["hull"], [t] + [_hull(lo, hi) for lo, hi in
                                                                root[1:3]])
            for value, (lo, hi) in zip(values, root[3:5], strict=True):
                if not (arb(lo) <= value and value <= arb(hi)):
                    raise ValueError(f"omega_c or v_r leaves the root box on {t}")
        bounds = []
        for leaf in leaves:  # the last child first, all the way down
            if leaf.get("reason") != "definite" or not _quadratic_leaf(
                    functions["Q"], leaf["box"], g, float(leaf["bound"] or 0)):
                raise ValueError(f"leaf {leaf['box']} does not hold: {leaf.get('reason')}")
            bounds.append(float(leaf["bound"]))
    finally:
        flint.ctx.prec = saved
    return {"leaves": len(bounds), "bound": min(bounds), "level": c}


# --- the torque side: a minimal affine evaluator of its own, on Arb balls throughout ---

TORQUE_FORMAT = "dcl_sym region torque certificate 1"


class _Form:
    """c + sum_j a_j eps_j + [-e, e], every number an Arb ball; eps_0.. eps_{ball-1} in
    the unit ball, the rest in [-1, 1] each; ``hull`` an interval that also holds it."""

    __slots__ = ("c", "a", "e", "ball", "hull", "_linear")

    def __init__(self, c, a, e, ball, hull=None):
        self.c, self.a, self.e, self.ball, self.hull = c, a, e, ball, hull
        self._linear = None

    def linear(self) -> arb:  # an upper bound of |a . eps| over the set (a and ball fixed)
        if self._linear is None:
            self._linear = _norm(self.a[:self.ball]) + sum(
                (abs(x) for x in self.a[self.ball:]), arb(0))
        return self._linear

    def range(self) -> arb:
        r = self.linear() + self.e
        value = (self.c - r).union(self.c + r)
        return value if self.hull is None else _meet(value, self.hull)

    def radius(self) -> arb:  # of x - c
        return _abs(self.range() - self.c).upper()


def _meet(x: arb, y: arb) -> arb:
    """The intersection of two intervals from its ends (Arb's own may be wider: [0.5,
    0.6] and [0, 1] give [-0.6, 0.6])."""
    a, b, c, d = x.lower(), y.lower(), x.upper(), y.upper()
    return (a if a >= b else b).union(c if c <= d else d)


def _times(x: arb, y: arb) -> arb:
    """The product of two intervals from the ends' products (a product of balls is
    wider: [1, 3]^2 gives [-1, 9])."""
    a, b, c, d = x.lower(), x.upper(), y.lower(), y.upper()
    return (a * c).union(a * d).union(b * c).union(b * d)


def _norm(v: list[arb]) -> arb:
    """An upper bound of the 2-norm (from the sum of squares' upper end: a sum of balls
    of squares may reach below 0)."""
    return sum((x * x for x in v), arb(0)).upper().sqrt()


def _const(v: arb, n: int, ball: int) -> _Form:
    return _Form(v, [arb(0)] * n, arb(0), ball)


def _fadd(x: _Form, y: _Form, s: int = 1) -> _Form:
    return _Form(x.c + s * y.c, [p + s * q for p, q in zip(x.a, y.a, strict=True)],
                 x.e + y.e, x.ball)


def _fmul(x: _Form, y: _Form) -> _Form:
    n = x.ball
    p, q, P, Q = x.a[:n], y.a[:n], x.a[n:], y.a[n:]
    pq = sum((u * v for u, v in zip(p, q, strict=True)), arb(0))
    one = lambda v: sum((abs(u) for u in v), arb(0))  # noqa: E731
    np_, nq, bp, bq = _norm(p), _norm(q), one(P), one(Q)
    a = [x.c * v + y.c * u for u, v in zip(x.a, y.a, strict=True)]
    e = (np_ * nq / 2 + np_ * bq + bp * nq + bp * bq + x.e * (abs(y.c) + nq + bq)
         + y.e * (abs(x.c) + np_ + bp) + x.e * y.e)
    return _Form(x.c * y.c + pq / 2, a, e, n)


def _tanh(x: arb) -> arb:
    return _from_ends("tanh")(x)


def _root(x: arb) -> arb:
    return _from_ends("sqrt")(x)


#: f, f' and f'' on balls, for the elementary functions of the torque law (products of
#: wide balls from their ends: a product of balls may hold 0, and 2 / x^3 of [1.6, 3.0]
#: then comes out nan, which dropped the second-order form of every wide 1/x).
_SLOPES = {
    ca.OP_SIN: (lambda x: x.sin(), lambda x: x.cos(), lambda x: -x.sin()),
    ca.OP_COS: (lambda x: x.cos(), lambda x: -x.sin(), lambda x: -x.cos()),
    ca.OP_TANH: (_tanh, lambda x: 1 - _square(_tanh(x)),
                 lambda x: -2 * _times(_tanh(x), 1 - _square(_tanh(x)))),
    ca.OP_SQRT: (_root, lambda x: 1 / (2 * _root(x)),
                 lambda x: -1 / (4 * _times(x, _root(x)))),
    ca.OP_INV: (lambda x: 1 / x, lambda x: -1 / _square(x),
                lambda x: 2 / _times(x, _square(x))),
    ca.OP_ASIN: (lambda x: x.asin(), lambda x: 1 / _root(1 - _square(x)),
                 lambda x: _times(x, 1 / _times(1 - _square(x), _root(1 - _square(x))))),
}


def _felementary(op: int, x: _Form) -> _Form:
    """f(x) by the narrower of the mean value form (slope the midpoint of f' over the
    span) and Taylor's of order two at c (f''(span) (x - c)^2 / 2 in [min(f'', 0),
    max(f'', 0)] R^2 / 2); the span holds c and x's range (the mean value point lies
    between them)."""
    f, slope, curvature = _SLOPES[op]
    span = x.range().union(x.c)
    R = x.radius()
    d = slope(span)
    alpha = d.mid()
    best = (abs(alpha) * x.e + _abs(d - alpha).upper() * R, alpha, arb(0))
    k, beta = curvature(span), slope(x.c)
    if k.is_finite() and beta.is_finite():
        low = (k.lower() if k.lower() < 0 else arb(0)) * R * R / 2
        high = (k.upper() if k.upper() > 0 else arb(0)) * R * R / 2
        e = abs(beta) * x.e + (high - low) / 2
        if (e < best[0]) is True:
            best = (e, beta, (low + high) / 2)
    e, alpha, shift = best
    value = f(x.c) + shift
    if not (value.is_finite() and e.is_finite()):
        raise ValueError(f"the checker cannot enclose operation {op} at {x.range()}")
    return _Form(value, [alpha * v for v in x.a], e, x.ball)


def _faffine(f: ca.Function, inputs: list[list[_Form]]) -> list[list[_Form]]:
    """The outputs of f on affine forms (the torque law's operations only)."""
    n, ball = len(inputs[0][0].a), inputs[0][0].ball
    work: dict[int, _Form] = {}
    out = [[None] * f.numel_out(k) for k in range(f.n_out())]
    for k in range(f.n_instructions()):
        op, i, o = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        args = [work[j] for j in i] if op not in (ca.OP_INPUT, ca.OP_CONST) else []
        if op == ca.OP_INPUT:
            value = inputs[i[0]][i[1]]
        elif op == ca.OP_OUTPUT:
            rows, cols = f.sparsity_out(o[0]).get_triplet()
            out[o[0]][rows[o[1]] + cols[o[1]] * f.size1_out(o[0])] = work[i[0]]
            continue
        elif op == ca.OP_CONST:
            value = _const(arb(f.instruction_constant(k)), n, ball)
        elif op in (ca.OP_ADD, ca.OP_SUB):
            value = _fadd(*args, s=1 if op == ca.OP_ADD else -1)
        elif op == ca.OP_NEG:
            value = _fadd(_const(arb(0), n, ball), args[0], s=-1)
        elif op == ca.OP_TWICE:
            value = _fadd(args[0], args[0])
        elif op in (ca.OP_MUL, ca.OP_SQ):
            value = _fmul(args[0], args[-1])
        elif op == ca.OP_DIV:
            value = _fmul(args[0], _felementary(ca.OP_INV, args[1]))
        elif op in _SLOPES:
            value = _felementary(op, args[0])
        elif op in (ca.OP_FMIN, ca.OP_FMAX):  # decided on the ranges, or refused
            x, y = args
            low = x if x.range() <= y.range() else y if y.range() <= x.range() else None
            if low is None:
                raise ValueError("the checker does not enclose an undecided fmin/fmax")
            value = low if op == ca.OP_FMIN else (y if low is x else x)
        else:
            raise ValueError(f"the checker does not enclose operation {op} on forms")
        if op in _OPS and op != ca.OP_CONST:  # the node's interval, from the ranges
            ranges = [a.range() for a in args]
            hull = (_square(ranges[0]) if op == ca.OP_SQ or (op == ca.OP_MUL and i[0] == i[1])
                    else _times(*ranges) if op == ca.OP_MUL else _OPS[op](*ranges))
            if hull.is_finite():
                value.hull = hull if value.hull is None else _meet(value.hull, hull)
        work[o[0]] = value
    return out


def check_torque(text: str, tau_max: float | None = None, span: float | None = None
                 ) -> dict:
    """Re-check a torque certificate (dcl_sym.verify.region_torque) with this module's
    own affine forms: the leaves cover [0, span] x the unit ball (:func:`_cover_holds`:
    every time and every point of the disk of (xi_1, xi_2) lies in a leaf's slice and
    square, or the whole ball), and on each leaf the upper bound of |tau_i| +
    |tau_dot_i| / k is below tau_max for both wheels and not above the recorded bound by
    more than 10 % (the two evaluators differ in detail).  Returns the leaves, the
    largest bound and the level; raises ValueError at the first thing that does not
    hold."""
    cert = json.loads(text)
    if cert.get("format") != TORQUE_FORMAT:
        raise ValueError(f"not a torque certificate: format {cert.get('format')!r}")
    for name, value in (("tau_max", tau_max), ("span", span)):
        if value is not None and cert[name] != value:
            raise ValueError(f"the certificate's {name} {cert[name]} is not the claim's")
    if not cert["evaluated_at"] >= cert["level"]:
        raise ValueError("the certificate was evaluated below its level")
    f = ca.Function.deserialize(cert["function"])
    leaves = [(float(lo), float(hi), None if cell is None else tuple(tuple(map(float, r))
                                                                   for r in cell), bound)
              for lo, hi, cell, bound in cert["leaves"]]
    if not _cover_holds(leaves, float(cert["span"])):
        raise ValueError("the leaves do not cover the period and the ball")
    worst = 0.0
    for low, high, cell, bound in leaves:
        for h in slice_bounds(f, low, high, cert["evaluated_at"], cert["rate"], cell):
            if not (h < arb(cert["tau_max"]) and float(h) <= bound * 1.1):
                raise ValueError(f"the slice [{low}, {high}] does not hold: {h} N m "
                                 f"(recorded {bound})")
            worst = max(worst, float(h))
    return {"leaves": len(leaves), "bound": worst, "level": cert["level"]}


_WHOLE = ((-1.0, 1.0), (-1.0, 1.0))


def _least_square(square) -> Fraction:
    """The exact least |(xi_1, xi_2)|^2 over a square."""
    return sum((Fraction(0) if lo <= 0 <= hi else min(Fraction(lo) ** 2, Fraction(hi) ** 2)
                for lo, hi in square), Fraction(0))


def _cover_holds(leaves: list, span: float) -> bool:
    """Whether every t in [0, span] and every point of the unit disk of (xi_1, xi_2)
    lies in some leaf (a leaf without a cell holds the whole ball; one with a square
    holds the ball's part over it: its other seven coordinates' radius is computed from
    the square in :func:`slice_bounds`).  Between consecutive ends of the leaves' slices
    the leaves that span the gap must cover the disk: a square of [-1, 1]^2 is covered
    when a leaf's square holds it or it misses the open disk (d^2 >= 1: its one point
    on the circle lies in a square nearer 0 too), else its quarters must be."""
    ends = sorted({0.0, span, *(lo for lo, *_ in leaves), *(hi for _, hi, *_ in leaves)})
    if ends[0] != 0.0 or ends[-1] != span or any(lo < 0 or hi > span for lo, hi, *_ in leaves):
        return False
    smallest = min((hi - lo for _, _, cell, _ in leaves if cell is not None
                    for lo, hi in cell), default=2.0)

    def disk(square, squares) -> bool:
        if any(s is None or all(o[0] <= r[0] and r[1] <= o[1]
                                for r, o in zip(square, s, strict=True)) for s in squares):
            return True
        if _least_square(square) >= 1:
            return True
        (a, b), (c, d) = square
        if b - a < smallest:  # narrower than every leaf's square and not held
            return False
        u, v = (a + b) / 2, (c + d) / 2
        return all(disk(q, squares) for q in (((a, u), (c, v)), ((a, u), (v, d)),
                                               ((u, b), (c, v)), ((u, b), (v, d))))

    starts: dict[float, list[int]] = {}
    for k, (lo, *_) in enumerate(leaves):
        starts.setdefault(lo, []).append(k)
    active: set[int] = set()  # the leaves whose slice holds the gap (a sweep over t)
    for low, high in zip(ends, ends[1:], strict=False):
        active |= set(starts.get(low, []))
        active = {k for k in active if leaves[k][1] >= high}
        if not active or not disk(_WHOLE, [leaves[k][2] for k in active]):
            return False
    return True


def slice_bounds(f: ca.Function, low: float, high: float, level: float, rate: float,
                 cell=None) -> list[arb]:
    """Upper bounds of |tau_i| + |tau_dot_i| / rate, one per wheel, over t in [low, high]
    and xi in the unit ball (``cell`` None) or in its part over a square of (xi_1, xi_2)
    (the square's two coordinates in boxes, the other seven in the ball of radius
    sqrt(1 - d^2), d the square's least distance from 0), by this module's affine forms
    (f the torque demand (t, xi, c) -> (tau, tau_dot))."""
    n = 10
    saved, flint.ctx.prec = flint.ctx.prec, 64
    try:
        if cell is None:
            ball = 9
            xi = [_Form(arb(0), [arb(int(j == k)) for k in range(n)], arb(0), ball)
                  for j in range(9)]
        else:
            ball = 7
            d2 = _least_square(cell)
            rho = (1 - arb(d2.numerator) / arb(d2.denominator)).sqrt().upper()
            rest = [_Form(arb(0), [rho if j == k else arb(0) for k in range(n)], arb(0), ball)
                    for j in range(7)]
            boxes = [_hull(lo, hi) for lo, hi in cell]
            squares = [_Form(b.mid(), [b.rad() if k == 7 + j else arb(0) for k in range(n)],
                             arb(0), ball) for j, b in enumerate(boxes)]
            xi = [rest[0], *squares, *rest[1:]]
        t = _hull(low, high)
        time = _Form(t.mid(), [arb(0)] * 9 + [t.rad()], arb(0), ball)
        tau, tau_dot = _faffine(f, [[time], xi, [_const(arb(level), n, ball)]])
        return [(_abs(x.range()) + _abs(y.range()) / arb(rate)).upper()
                for x, y in zip(tau, tau_dot, strict=True)]
    finally:
        flint.ctx.prec = saved
