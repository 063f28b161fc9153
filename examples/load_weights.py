#!/usr/bin/env python3
"""Rebuild H_d, its gradient and the controller u(x) from a weights file alone.

The file is the `neural-ida-pbc` JSON (version 1) that `nidapbc train` and
the explorer write. Nothing of the project is imported: numpy and the file
are enough, which is the point (any tool can use a trained controller).

    python3 examples/load_weights.py WEIGHTS.json STATES.csv OUT.csv

STATES.csv holds one state per line, q..., p... separated by commas; OUT.csv
gets h_d, dh_d_dx1..dh_d_dx2n, u1..un per state (the columns of
`nidapbc eval`).

The method (see SPEC §5 and §8 beside the repository):
    H_d = H + H_a,   H = 1/2 p' M(q)^-1 p + U(q)
    u = -(I + J1)' dH_d/dq + (J2 - D - R2) dH_d/dp + dH/dq + D dH/dp
    R2 = L L' + eps I, L lower-triangular, filled row by row from the r_a output
"""

import json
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


def plant_energy_gradient(system, q, p):
    """dH/dq and dH/dp of the pendulum or the double pendulum (SPEC §1)."""
    params = system["params"]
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


def main(argv):
    if len(argv) != 4:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    with open(argv[1]) as f:
        doc = json.load(f)
    if doc.get("format") != "neural-ida-pbc" or doc.get("version") != 1:
        print(f"{argv[1]}: not a neural-ida-pbc version 1 file", file=sys.stderr)
        return 1
    n = len(doc["design"]["q_star"])
    states = np.loadtxt(argv[2], delimiter=",", ndmin=2)
    header = ["h_d"] + [f"dh_d_dx{j + 1}" for j in range(2 * n)] + [f"u{i + 1}" for i in range(n)]
    with open(argv[3], "w") as out:
        out.write(",".join(header) + "\n")
        for x in states:
            h_d, h_d_grad, u = evaluate(doc, x)
            values = [h_d, *h_d_grad, *u]
            out.write(",".join(repr(float(v)) for v in values) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
