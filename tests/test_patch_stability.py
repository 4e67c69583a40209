"""The tangent of a patch under affine boundary data stays positive definite at large strain.

The neo-Hookean law of the project (isochoric J^(-2/3) I1 plus a convex W_vol(J)) is
polyconvex, hence quasiconvex: under affine boundary data the homogeneous deformation
minimises the energy among all deformations, and so among the finite-element ones of a
conforming displacement discretisation. Its tangent restricted to the interior dofs must
then be positive definite at every homogeneous state, however large the strain: a test of
the geometric and material parts of the tangent that no small-strain check reaches.
F-bar p = 1 is not a conforming discretisation of the same energy, and assumed-strain
hexahedra are known to develop spurious (hourglass) instabilities at large compression
(Wriggers & Reese 1996, for EAS); the test measures that F-bar here does not, for the
states the hard contact cases reach (surface shear to gamma = 3, plane-strain compression
to lambda = 0.45, both with kappa/mu = 50, nu = 0.49).
"""

import mfem.ser as mfem
import numpy as np
import pytest

from mfemcontact.fem.assembly import BatchedHyperelasticity
from mfemcontact.physics.materials import MaterialLaw

KAPPA_OVER_MU = 2 * (1 + 0.49) / (3 * (1 - 2 * 0.49))


class _Position(mfem.VectorPyCoefficient):
    def EvalValue(self, x):
        return list(x)


def smallest_eigenvalue(F, order, locking, n=4, kappa_over_mu=KAPPA_OVER_MU):
    """Smallest eigenvalue of the interior tangent of a unit cube of n^3 hexes (p = order) at x = F X, over mu h."""
    mesh = mfem.Mesh.MakeCartesian3D(n, n, n, mfem.Element.HEXAHEDRON, 1.0, 1.0, 1.0, False)
    fec = mfem.H1_FECollection(order, 3)
    fes = mfem.FiniteElementSpace(mesh, fec, 3, mfem.Ordering.byVDIM)
    gf = mfem.GridFunction(fes)
    gf.ProjectCoefficient(_Position(3))
    X = gf.GetDataArray().copy().reshape(-1, 3)
    body = BatchedHyperelasticity(fes, MaterialLaw.neo_hookean(1.0, kappa_over_mu), locking=locking)
    _, r, K = body.residual_and_tangent((X @ (F - np.eye(3)).T).ravel())
    interior = np.repeat(np.all((X > 1e-9) & (X < 1 - 1e-9), axis=1), 3)
    Ki = K[interior][:, interior].toarray()
    # the homogeneous state is in equilibrium: no interior force
    assert np.abs(r[interior]).max() < 1e-10 * np.abs(r).max()
    return np.linalg.eigvalsh(0.5 * (Ki + Ki.T))[0] * n


def _shear(g, lam=1.0):
    F = np.diag([lam, 1.0, 1.0 / lam])
    F[0, 2] = g
    return F


@pytest.mark.parametrize("order, locking, n", [(1, "none", 4), (2, "none", 2), (1, "fbar", 4)])
@pytest.mark.parametrize("F", [_shear(1.0), _shear(3.0), _shear(0.0, 0.45), _shear(2.0, 0.5)],
                         ids=["shear1", "shear3", "compress0.45", "shear2+compress0.5"])
def test_affine_state_tangent_is_positive_definite(F, order, locking, n):
    assert smallest_eigenvalue(F, order, locking, n) > 0.1


def test_the_check_sees_an_unstable_state():
    """A law that loses convexity (W_vol with kappa < 0) gives a negative eigenvalue."""
    assert smallest_eigenvalue(_shear(1.0), 1, "none", kappa_over_mu=-2.0) < 0
