"""Manufactured solution at finite strain: H1 and L2 error rates p and p + 1."""

import mfem.ser as mfem
import numpy as np
import pytest

from mfemcontact.solvers import newton
from mfemcontact.fem.body import ElasticBody, StaticProblem, direct_solve
from mfemcontact.fem.spaces import integration_rule, quadrature_data, reference_shapes
from mfemcontact.physics.materials import MaterialLaw, evaluate

A = 0.1  # amplitude: |Grad u| up to pi A ~ 0.31 (finite strain)
LAW = MaterialLaw.neo_hookean(1.0, 3.0)


def u_exact(X):
    return A * np.array([np.sin(np.pi * X[1]), np.sin(np.pi * X[2]), np.sin(np.pi * X[0])])


def grad_exact(X):
    """Grad u at points X of shape (3, ...): array (3, 3, ...)."""
    X = np.asarray(X, dtype=float)
    G = np.zeros((3, 3) + X.shape[1:])
    G[0, 1] = A * np.pi * np.cos(np.pi * X[1])
    G[1, 2] = A * np.pi * np.cos(np.pi * X[2])
    G[2, 0] = A * np.pi * np.cos(np.pi * X[0])
    return G


def body_force(X, h=1e-5):
    """b = -Div P(F(X)) by central differences of the exact stress field."""
    Fs = []
    for j in range(3):
        for s in (1.0, -1.0):
            Xs = np.array(X, dtype=float)
            Xs[j] += s * h
            Fs.append(np.eye(3) + grad_exact(Xs[:, None])[:, :, 0])
    _, P, _ = evaluate(LAW, np.array(Fs), tangent=False)
    div = sum((P[2 * j, :, j] - P[2 * j + 1, :, j]) / (2 * h) for j in range(3))
    return -div


def errors(body, ut, int_order):
    """L2 and H1-seminorm errors by Gauss quadrature of order ``int_order``."""
    fes = body.fes
    qd = quadrature_data(fes, int_order)
    N = reference_shapes(fes.GetFE(0), integration_rule(fes, int_order))  # (nq, nd)
    nd = N.shape[1]
    ue = body.prolong(ut)[qd.vdofs].reshape(-1, 3, nd)
    Xe = body.X.reshape(-1)[qd.vdofs].reshape(-1, 3, nd)
    G = np.einsum("qam,eqmj->eqaj", qd.dNdxi, qd.Jinv)
    w = qd.weights[None, :] * qd.detJ
    Xq = np.einsum("eca,qa->ceq", Xe, N)
    du = np.einsum("eca,qa->ceq", ue, N) - u_exact(Xq)
    dG = np.einsum("eca,eqaj->cjeq", ue, G) - grad_exact(Xq)
    return np.sqrt(np.sum(w * np.sum(du ** 2, axis=0))), np.sqrt(np.sum(w * np.sum(dG ** 2, axis=(0, 1))))


def solve_on(n, p):
    mesh = mfem.Mesh.MakeCartesian3D(n, n, n, mfem.Element.HEXAHEDRON, 1.0, 1.0, 1.0)
    body = ElasticBody(mesh, p, LAW)
    fixed = body.essential_true_dofs(range(1, 7))
    g = body.project(u_exact)
    prob = StaticProblem(body, fixed, g, body.body_force(body_force))
    x0 = prob.predictor(np.zeros(body.n_true), direct_solve)
    res = newton.solve(prob, x0, direct_solve,
                       newton.NewtonOptions(rtol=1e-11, atol=1e-13))
    assert res.converged, res.reason
    return errors(body, prob.full(res.x), 2 * p + 4)


@pytest.mark.parametrize("p,ns", [(1, (3, 6, 12)), (2, (2, 4, 8))])
def test_manufactured_solution_rates(p, ns):
    h = 1.0 / np.array(ns)
    err = np.array([solve_on(n, p) for n in ns])
    rate_l2 = np.polyfit(np.log(h), np.log(err[:, 0]), 1)[0]
    rate_h1 = np.polyfit(np.log(h), np.log(err[:, 1]), 1)[0]
    print(f"p={p}: L2 errors {err[:, 0]}, rate {rate_l2:.3f}; H1 errors {err[:, 1]}, rate {rate_h1:.3f}")
    assert abs(rate_h1 - p) < 0.2
    assert abs(rate_l2 - (p + 1)) < 0.2
