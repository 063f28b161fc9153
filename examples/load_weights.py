#!/usr/bin/env python3
"""Rebuild H_d, its gradient and the controller u(x) from a weights file alone.

The file is the `neural-ida-pbc` JSON (version 1) that `nidapbc train` and
the explorer write, of either family: the paper's fully actuated plants
(`pendulum`, `double_pendulum`), a plant file (`file`: the file carries the
plant's formulas, which this script evaluates itself) or the underactuated
ones (`inertia_wheel`, `ball_beam`). Nothing of the project is imported:
numpy and the file are enough, which is the point (any tool can use a
trained controller).

    python3 examples/load_weights.py WEIGHTS.json STATES.csv OUT.csv

STATES.csv holds one state per line, q..., p... separated by commas; OUT.csv
gets h_d, dh_d_dx1..dh_d_dx2n, u1..um per state (the columns of
`nidapbc eval`; m = n inputs for the paper's plants, m = 1 for the
underactuated ones, n = 2).

The method (docs/METHOD.md; the file's layout: README.md, "The weights file"):

Fully actuated (§1, §3, §5):
    H_d = H + H_a,   H = 1/2 p' M(q)^-1 p + U(q)
    u = -(I + J1)' dH_d/dq + (J2 - D - R2) dH_d/dp + dH/dq + D dH/dp
    R2 = L L' + eps I, L lower-triangular, filled row by row from the r_a output

Underactuated (§9), one input G (2 x 1):
    H_d = 1/2 p' M_d(q)^-1 p + V_d(q),   V_d from the v_d network
    M_d, J2 = [[0, j(q).p], [-j(q).p, 0]]: constant (J2 = 0), Ortega et al.'s
        ball-and-beam M_d(q), J2, or learned: M_d = L L' + eps I,
        L = [[L11, 0], [L21, L22]] and j = (j1, j2) from the shape network
    u = (G'G)^-1 G' (dH/dq - M_d M^-1 dH_d/dq + J2 M_d^-1 p) - K_v G' M_d^-1 p
"""

import ast
import json
import math
import sys

import numpy as np


def mlp(layers, x):
    """Value and input gradient of a tanh MLP with a linear last layer.

    `layers` are the file's {"weight": out x in, "bias": out}; returns the
    outputs (k,) and their Jacobian (k, len(x))."""
    value = np.asarray(x, dtype=float)
    jacobian = np.eye(len(value))
    for index, layer in enumerate(layers):
        weight = np.asarray(layer["weight"], dtype=float)
        bias = np.asarray(layer["bias"], dtype=float)
        value = weight @ value + bias
        jacobian = weight @ jacobian
        if index < len(layers) - 1:
            value = np.tanh(value)
            jacobian = (1.0 - value**2)[:, None] * jacobian
    return value, jacobian


# ---------------------------------------------------------------------------
# Plant files (docs/METHOD.md, "Describing a plant"): the formulas of M(q) and
# V(q), evaluated with first derivatives by forward-mode dual numbers.


class Dual:
    """A value and its gradient with respect to the coordinates."""

    __slots__ = ("value", "grad")

    def __init__(self, value, grad):
        self.value, self.grad = float(value), grad

    @staticmethod
    def lift(x, n):
        return x if isinstance(x, Dual) else Dual(x, np.zeros(n))

    def __add__(self, o):
        o = Dual.lift(o, len(self.grad))
        return Dual(self.value + o.value, self.grad + o.grad)

    def __sub__(self, o):
        o = Dual.lift(o, len(self.grad))
        return Dual(self.value - o.value, self.grad - o.grad)

    def __mul__(self, o):
        o = Dual.lift(o, len(self.grad))
        return Dual(self.value * o.value, self.grad * o.value + o.grad * self.value)

    def __truediv__(self, o):
        o = Dual.lift(o, len(self.grad))
        return Dual(self.value / o.value, (self.grad * o.value - o.grad * self.value) / o.value**2)

    def __neg__(self):
        return Dual(-self.value, -self.grad)

    def __pow__(self, o):
        o = Dual.lift(o, len(self.grad))
        if not o.grad.any():
            k = o.value
            if k == int(k):
                # x^k for an integer k: also right for x <= 0
                return Dual(self.value**k, self.grad * (k * self.value ** (k - 1) if k != 0 else 0.0))
            return Dual(self.value**k, self.grad * (k * self.value ** (k - 1)))
        # x^y = exp(y ln x)
        return apply("exp", o * apply("log", self))


def apply(name, x):
    """name(x) and its derivative: the formulas' functions."""
    v = x.value
    table = {
        "sin": (math.sin, math.cos),
        "cos": (math.cos, lambda t: -math.sin(t)),
        "tan": (math.tan, lambda t: 1.0 / math.cos(t) ** 2),
        "exp": (math.exp, math.exp),
        "log": (lambda t: math.log(t) if t > 0 else (-math.inf if t == 0 else math.nan), lambda t: 1.0 / t),
        "sqrt": (math.sqrt, lambda t: 0.5 / math.sqrt(t)),
        "sinh": (math.sinh, math.cosh),
        "cosh": (math.cosh, math.sinh),
        "tanh": (math.tanh, lambda t: 1.0 - math.tanh(t) ** 2),
        "asinh": (math.asinh, lambda t: 1.0 / math.sqrt(1.0 + t * t)),
        "abs": (abs, lambda t: math.copysign(1.0, t) if t != 0 else 0.0),
    }
    if name not in table:
        raise ValueError(f"unknown function {name!r}")
    f, df = table[name]
    return Dual(f(v), x.grad * df(v))


def formula_value(text, env, n):
    """A plant file's formula (or number) at env (name -> Dual or float)."""
    if isinstance(text, (int, float)):
        return Dual(text, np.zeros(n))
    # The formulas' ^ is Python's ** (same precedence and associativity).
    tree = ast.parse(str(text).replace("^", "**"), mode="eval")

    def walk(node):
        if isinstance(node, ast.Expression):
            return walk(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return Dual(node.value, np.zeros(n))
        if isinstance(node, ast.Name):
            if node.id == "pi":
                return Dual(math.pi, np.zeros(n))
            if node.id not in env:
                raise ValueError(f"unknown name {node.id!r} in {text!r}")
            return Dual.lift(env[node.id], n)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            inner = walk(node.operand)
            return -inner if isinstance(node.op, ast.USub) else inner
        if isinstance(node, ast.BinOp):
            a, b = walk(node.left), walk(node.right)
            ops = {ast.Add: Dual.__add__, ast.Sub: Dual.__sub__, ast.Mult: Dual.__mul__,
                   ast.Div: Dual.__truediv__, ast.Pow: Dual.__pow__}
            for kind, op in ops.items():
                if isinstance(node.op, kind):
                    return op(a, b)
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and len(node.args) == 1:
            return apply(node.func.id, walk(node.args[0]))
        raise ValueError(f"{text!r} is not a formula of this tool")

    return walk(tree)


def file_plant_at(system, q):
    """M(q), dM/dq_i (one matrix per i) and V, dV/dq of a plant file."""
    plant = system["plant"]
    n = len(plant["coordinates"])
    env = dict(plant.get("parameters", {}))
    env.update(system.get("params", {}))
    for i, name in enumerate(plant["coordinates"]):
        env[name] = Dual(q[i], np.eye(n)[i])
    entries = [[formula_value(e, env, n) for e in row] for row in plant["energy"]["mass_matrix"]]
    # The tool uses the upper triangle (the file's lower one must agree).
    mass = np.array([[entries[min(i, j)][max(i, j)].value for j in range(n)] for i in range(n)])
    mass_grad = [
        np.array([[entries[min(i, j)][max(i, j)].grad[k] for j in range(n)] for i in range(n)])
        for k in range(n)
    ]
    potential = formula_value(plant["energy"]["potential"], env, n)
    return mass, mass_grad, potential.value, potential.grad


def file_plant_energy(system, q, p):
    """H, dH/dq and dH/dp of a plant file."""
    mass, mass_grad, v, v_grad = file_plant_at(system, q)
    velocity = np.linalg.solve(mass, p)
    dh_dq = np.array([-0.5 * velocity @ dm @ velocity for dm in mass_grad]) + v_grad
    return 0.5 * p @ velocity + v, dh_dq, velocity


def plant_energy_gradient(system, q, p):
    """dH/dq and dH/dp of the pendulum or the double pendulum (docs/METHOD.md §1)."""
    params = system["params"]
    if system["name"] == "file":
        _, dh_dq, dh_dp = file_plant_energy(system, q, p)
        return dh_dq, dh_dp
    if system["name"] == "pendulum":
        m, l, g = params["m"], params["l"], params["g"]
        return (np.array([m * g * l * np.sin(q[0])]), np.array([p[0] / (m * l * l)]))
    m1, m2, l1, l2, g = (params[k] for k in ("m1", "m2", "l1", "l2", "g"))
    c = m2 * l1 * l2 * np.cos(q[0] - q[1])
    s = m2 * l1 * l2 * np.sin(q[0] - q[1])
    mass = np.array([[(m1 + m2) * l1 * l1, c], [c, m2 * l2 * l2]])
    velocity = np.linalg.solve(mass, p)  # M^-1 p = dH/dp
    # dM/dq1 = [[0, -s], [-s, 0]] = -dM/dq2;  dK/dqi = -1/2 v' (dM/dqi) v
    d_mass_q1 = np.array([[0.0, -s], [-s, 0.0]])
    dk_dq1 = -0.5 * velocity @ d_mass_q1 @ velocity
    du_dq = np.array([(m1 + m2) * g * l1 * np.sin(q[0]), m2 * g * l2 * np.sin(q[1])])
    return du_dq + np.array([dk_dq1, -dk_dq1]), velocity


def plant_energy(system, q, p):
    params = system["params"]
    if system["name"] == "file":
        return file_plant_energy(system, q, p)[0]
    if system["name"] == "pendulum":
        m, l, g = params["m"], params["l"], params["g"]
        return 0.5 * p[0] ** 2 / (m * l * l) + m * g * l * (1.0 - np.cos(q[0]))
    m1, m2, l1, l2, g = (params[k] for k in ("m1", "m2", "l1", "l2", "g"))
    c = m2 * l1 * l2 * np.cos(q[0] - q[1])
    mass = np.array([[(m1 + m2) * l1 * l1, c], [c, m2 * l2 * l2]])
    kinetic = 0.5 * p @ np.linalg.solve(mass, p)
    return kinetic + (m1 + m2) * g * l1 * (1.0 - np.cos(q[0])) + m2 * g * l2 * (1.0 - np.cos(q[1]))


def damping_r2(r_a, x, n):
    """R2(x) = L L' + eps I from the r_a network's n(n+1)/2 outputs."""
    out, _ = mlp(r_a["layers"], x)
    lower = np.zeros((n, n))
    k = 0
    for i in range(n):
        for j in range(i + 1):
            lower[i, j] = out[k]
            k += 1
    return lower @ lower.T + r_a["epsilon"] * np.eye(n)


def evaluate(doc, x):
    """(H_d, dH_d/dx, u) at the state x = (q, p)."""
    system, design = doc["system"], doc["design"]
    n = len(design["q_star"])
    q, p = np.asarray(x[:n], dtype=float), np.asarray(x[n:], dtype=float)
    h_a, h_a_jacobian = mlp(doc["h_a"]["layers"], x)
    dh_dq, dh_dp = plant_energy_gradient(system, q, p)
    h_d = plant_energy(system, q, p) + h_a[0]
    h_d_grad = np.concatenate([dh_dq, dh_dp]) + h_a_jacobian[0]
    dhd_dq, dhd_dp = h_d_grad[:n], h_d_grad[n:]
    a = np.eye(n) + np.asarray(design["j1"], dtype=float)
    j2 = np.asarray(design["j2"], dtype=float)
    d = np.asarray(system["damping"], dtype=float)
    r2 = damping_r2(doc["r_a"], x, n)
    u = -a.T @ dhd_dq + (j2 - d - r2) @ dhd_dp + dh_dq + d @ dh_dp
    return h_d, h_d_grad, u


# ---------------------------------------------------------------------------
# Underactuated plants (docs/METHOD.md §9): n = 2, one input. Plain floats
# and 2 x 2 lists, the operations in the order the tool does them.

UNDERACTUATED = ("inertia_wheel", "ball_beam")
SQRT_2 = math.sqrt(2.0)
M_D_EPSILON = 1e-2  # eps of a learned M_d, when a file does not say


def inverse2(m):
    """A 2 x 2 inverse by the adjugate, entries divided by the determinant."""
    det = m[0][0] * m[1][1] - m[1][0] * m[0][1]
    return [[m[1][1] / det, -m[0][1] / det], [-m[1][0] / det, m[0][0] / det]]


def inverse2_recip(m):
    """A 2 x 2 inverse by the adjugate times 1/det (how M_d^-1 is formed)."""
    inv = 1.0 / (m[0][0] * m[1][1] - m[0][1] * m[1][0])
    return [[m[1][1] * inv, -m[0][1] * inv], [-m[1][0] * inv, m[0][0] * inv]]


def mat_vec2(m, v):
    return [m[0][0] * v[0] + m[0][1] * v[1], m[1][0] * v[0] + m[1][1] * v[1]]


def under_plant(system, q):
    """M(q), dM/dq_i, dV/dq and G of the wheel pendulum, the ball and beam or
    an underactuated plant file (G as the weights file writes it)."""
    params = system["params"]
    if system["name"] == "file":
        mass, mass_grad, _, v_grad = file_plant_at(system, q)
        g_in = [float(row[0]) for row in system["input_matrix"]]
        return mass.tolist(), [d.tolist() for d in mass_grad], list(v_grad), g_in
    if system["name"] == "inertia_wheel":
        i1, i2, m3 = params["i1"], params["i2"], params["m3"]
        mass = [[i1, 0.0], [0.0, i2]]
        mass_grad = [[[0.0, 0.0], [0.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]]]
        v_grad = [-m3 * math.sin(q[0]), 0.0]  # V = m3 (cos q1 - 1)
        g_in = [-1.0, 1.0]
    else:
        l, g = params["l"], params["g"]
        mass = [[1.0, 0.0], [0.0, l * l + q[0] * q[0]]]
        mass_grad = [[[0.0, 0.0], [0.0, 2.0 * q[0]]], [[0.0, 0.0], [0.0, 0.0]]]
        v_grad = [g * math.sin(q[1]), g * q[0] * math.cos(q[1])]  # V = g q1 sin q2
        g_in = [0.0, 1.0]
    written = system.get("input_matrix")
    if written is not None and any(abs(row[0] - gi) > 1e-12 for row, gi in zip(written, g_in)):
        raise ValueError(f"system.input_matrix {written} is not the {system['name']}'s G = {g_in}")
    return mass, mass_grad, v_grad, g_in


def file_baseline_shaping(system, q):
    """M_d(q), dM_d/dq_i and the J2 coefficients of a plant file's known
    solution ([baseline]): J2[0][1] = j(q).p, evaluated at p = e1 and e2."""
    plant = system["plant"]
    baseline = plant.get("baseline")
    if baseline is None:
        raise ValueError("design.inertia is file_baseline but the plant file has no [baseline]")
    names = plant["coordinates"]
    env = dict(plant.get("parameters", {}))
    env.update(system.get("params", {}))
    for i, name in enumerate(names):
        env[name] = Dual(q[i], np.eye(2)[i])
    entries = [[formula_value(e, env, 2) for e in row] for row in baseline["inertia"]]
    m_d = [[entries[min(i, j)][max(i, j)].value for j in range(2)] for i in range(2)]
    m_d_grad = [
        [[entries[min(i, j)][max(i, j)].grad[k] for j in range(2)] for i in range(2)]
        for k in range(2)
    ]
    j_coef = [0.0, 0.0]
    if baseline.get("j2") is not None:
        for k in range(2):
            at = dict(env)
            for i, name in enumerate(names):
                at["p_" + name] = 1.0 if i == k else 0.0
            j_coef[k] = formula_value(baseline["j2"][0][1], at, 2).value
    return m_d, m_d_grad, j_coef


def inertia_kind(inertia):
    """("constant", {a1, a2, a3}), ("ball_beam_analytic", {}), ("file_baseline", {}) or
    ("learned", {...})."""
    if isinstance(inertia, str):  # an externally tagged unit variant
        units = {"BallBeamAnalytic": "ball_beam_analytic", "FileBaseline": "file_baseline"}
        return units.get(inertia, inertia), {}
    if "kind" in inertia:
        return inertia["kind"], inertia
    ((name, fields),) = inertia.items()  # externally tagged {"Constant": {...}}
    names = {"Constant": "constant", "BallBeamAnalytic": "ball_beam_analytic", "Learned": "learned"}
    return names.get(name, name), fields or {}


def shaping(doc, q):
    """M_d(q), [dM_d/dq1, dM_d/dq2] and the J2 coefficients j(q)."""
    system, design = doc["system"], doc["design"]
    kind, fields = inertia_kind(design["inertia"])
    if kind == "constant":
        a1, a2, a3 = fields["a1"], fields["a2"], fields["a3"]
        zero = [[0.0, 0.0], [0.0, 0.0]]
        return [[a1, a2], [a2, a3]], [zero, zero], [0.0, 0.0]
    if kind == "ball_beam_analytic":
        if system["name"] != "ball_beam":
            raise ValueError(f"the analytic M_d is the ball and beam's, not the {system['name']}'s")
        l, q1 = system["params"]["l"], q[0]
        s = l * l + q1 * q1
        root = math.sqrt(s)
        m_d = [[SQRT_2 * root, s], [s, SQRT_2 * s * root]]
        dm = [[SQRT_2 * q1 / root, 2.0 * q1], [2.0 * q1, 3.0 * SQRT_2 * q1 * root]]
        return m_d, [dm, [[0.0, 0.0], [0.0, 0.0]]], [q1, -q1 * SQRT_2 / root]
    if kind == "file_baseline":
        return file_baseline_shaping(system, q)
    if kind == "learned":
        shape = doc["shape"]
        eps = shape.get("epsilon", M_D_EPSILON)
        out, jac = mlp(shape["layers"], q)
        out = [float(v) for v in out]

        def lower(v):
            return [[v[0], 0.0], [v[1], v[2]]]

        def times_transpose(a, b):  # a b'
            return [[a[i][0] * b[j][0] + a[i][1] * b[j][1] for j in range(2)] for i in range(2)]

        big_l = lower(out[:3])
        m_d = times_transpose(big_l, big_l)
        m_d[0][0] += eps
        m_d[1][1] += eps
        m_d_grad = []
        for i in range(2):
            d_l = lower([float(jac[k, i]) for k in range(3)])
            a, b = times_transpose(d_l, big_l), times_transpose(big_l, d_l)
            m_d_grad.append([[a[r][c] + b[r][c] for c in range(2)] for r in range(2)])
        return m_d, m_d_grad, [out[3], out[4]]
    raise ValueError(f"design.inertia: unknown kind {kind!r}")


def evaluate_under(doc, x):
    """(H_d, dH_d/dx, [u]) of an underactuated model at x = (q1, q2, p1, p2)."""
    system, design = doc["system"], doc["design"]
    q, p = [float(v) for v in x[:2]], [float(v) for v in x[2:]]
    mass, mass_grad, v_grad, g_in = under_plant(system, q)
    # dH/dq_i = -1/2 v' (dM/dq_i) v + dV/dq_i,  v = M^-1 p
    m_inv = inverse2(mass)
    v = mat_vec2(m_inv, p)
    h_q = []
    for i in range(2):
        mv = mat_vec2(mass_grad[i], v)
        h_q.append(-0.5 * (v[0] * mv[0] + v[1] * mv[1]) + v_grad[i])
    m_d, m_d_grad, j_coef = shaping(doc, q)
    v_d, v_d_jacobian = mlp(doc["v_d"]["layers"], q)
    v_d = float(v_d[0])
    v_d_grad = [float(v_d_jacobian[0, 0]), float(v_d_jacobian[0, 1])]
    # H_d = 1/2 p' y + V_d, y = M_d^-1 p = dH_d/dp,
    # dH_d/dq_i = dV_d/dq_i - 1/2 y' (dM_d/dq_i) y
    y = mat_vec2(inverse2_recip(m_d), p)
    h_d_q = []
    for i in range(2):
        my = mat_vec2(m_d_grad[i], y)
        h_d_q.append(v_d_grad[i] + 0.5 * -(y[0] * my[0] + y[1] * my[1]))
    # t = dH/dq - M_d M^-1 dH_d/dq + J2 M_d^-1 p,  J2 = [[0, j.p], [-j.p, 0]]
    m_d_m_inv = [
        [m_d[r][0] * m_inv[0][c] + m_d[r][1] * m_inv[1][c] for c in range(2)] for r in range(2)
    ]
    w = mat_vec2(m_d_m_inv, h_d_q)
    j = j_coef[0] * p[0] + j_coef[1] * p[1]
    t = [h_q[0] - w[0] + j * y[1], h_q[1] - w[1] - j * y[0]]
    # u = (G'G)^-1 G' t - K_v G' y
    gg = g_in[0] * g_in[0] + g_in[1] * g_in[1]
    u = (g_in[0] * t[0] + g_in[1] * t[1]) / gg - design["k_v"] * (g_in[0] * y[0] + g_in[1] * y[1])
    h_d = 0.5 * (p[0] * y[0] + p[1] * y[1]) + v_d
    return h_d, [h_d_q[0], h_d_q[1], y[0], y[1]], [u]


def is_underactuated(doc):
    """An underactuated model: by its plant's name, or a plant file's model
    with a v_d network."""
    name = doc.get("system", {}).get("name")
    return name in UNDERACTUATED or (name == "file" and "v_d" in doc)


def dimensions(doc):
    """(n, m): degrees of freedom and inputs."""
    if is_underactuated(doc):
        return len(doc["design"].get("q_star", [0.0, 0.0])), 1
    n = len(doc["design"]["q_star"])
    return n, n


def main(argv):
    if len(argv) != 4:
        usage = next(line for line in __doc__.splitlines() if "load_weights.py" in line)
        print("usage: " + usage.strip(), file=sys.stderr)
        return 2
    with open(argv[1]) as f:
        doc = json.load(f)
    if doc.get("format") != "neural-ida-pbc" or doc.get("version") != 1:
        print(f"{argv[1]}: not a neural-ida-pbc version 1 file", file=sys.stderr)
        return 1
    name = doc.get("system", {}).get("name")
    if name not in ("pendulum", "double_pendulum", "file") + UNDERACTUATED:
        print(f"{argv[1]}: unknown system {name!r}", file=sys.stderr)
        return 1
    n, m = dimensions(doc)
    law = evaluate_under if is_underactuated(doc) else evaluate
    states = np.loadtxt(argv[2], delimiter=",", ndmin=2)
    if states.size and states.shape[1] != 2 * n:
        print(f"{argv[2]}: {states.shape[1]} numbers per state, expected {2 * n}", file=sys.stderr)
        return 1
    header = ["h_d"] + [f"dh_d_dx{j + 1}" for j in range(2 * n)] + [f"u{i + 1}" for i in range(m)]
    with open(argv[3], "w") as out:
        out.write(",".join(header) + "\n")
        for x in states:
            try:
                h_d, h_d_grad, u = law(doc, x)
            except (KeyError, ValueError) as e:
                print(f"{argv[1]}: {e}", file=sys.stderr)
                return 1
            values = [h_d, *h_d_grad, *u]
            out.write(",".join(repr(float(v)) for v in values) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
