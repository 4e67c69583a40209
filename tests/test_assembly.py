"""Element integrator and batched assembly: against each other, finite differences and MFEM's C++."""

import mfem.ser as mfem
import numpy as np
import pytest
from conftest import distorted_box

from mfemcontact.fem.assembly import BatchedHyperelasticity
from mfemcontact.fem.spaces import conforming_prolongation, integration_rule, node_coordinates, to_scipy, vector_space
from mfemcontact.fem.integrator import HyperelasticIntegrator
from mfemcontact.physics.materials import MaterialLaw

MU, KAPPA = 1.3, 25.0
LAWS = {
    "neo-hookean": MaterialLaw.neo_hookean(MU, KAPPA),
    "mooney-rivlin": MaterialLaw.mooney_rivlin(MU, KAPPA),
    "linear": MaterialLaw.linear(MU, KAPPA),
}
CASES = [(law, p, lock) for law in LAWS for p in (1, 2, 3) for lock in ("none", "fbar")
         if not (p == 3 and lock == "fbar")]


def smooth_field(fes, rng, amp=0.08, noise=0.003):
    X = node_coordinates(fes)
    return (amp * np.sin(3 * X + np.array([0.3, 1.1, 2.0])) * X[:, [1, 2, 0]]
            + noise * rng.standard_normal(X.shape)).ravel()


def director(fes, law, lock, u):
    nlf = mfem.NonlinearForm(fes)
    integ = HyperelasticIntegrator(law, lock)
    nlf.AddDomainIntegrator(integ)
    uv = mfem.Vector(u)
    y = mfem.Vector(fes.GetVSize())
    nlf.Mult(uv, y)
    return nlf.GetEnergy(uv), y.GetDataArray().copy(), to_scipy(nlf.GetGradientMatrix(uv)), nlf


@pytest.mark.parametrize("law,p,lock", CASES)
def test_batched_equals_director(law, p, lock, rng):
    mesh = distorted_box(2, 2, 1)
    fec, fes = vector_space(mesh, p)
    u = smooth_field(fes, rng)
    E, r, K = BatchedHyperelasticity(fes, LAWS[law], lock).residual_and_tangent(u)
    Ed, rd, Kd, _ = director(fes, LAWS[law], lock, u)
    assert abs(E - Ed) <= 1e-12 * abs(E)
    assert np.abs(r - rd).max() <= 1e-12 * np.abs(r).max()
    assert abs(K - Kd).max() <= 1e-12 * abs(K).max()


@pytest.mark.parametrize("law,p,lock", CASES)
def test_residual_and_tangent_are_exact_derivatives(law, p, lock, rng):
    mesh = distorted_box(2, 1, 1)
    fec, fes = vector_space(mesh, p)
    u = smooth_field(fes, rng)
    B = BatchedHyperelasticity(fes, LAWS[law], lock)
    E, r, K = B.residual_and_tangent(u)
    d = rng.standard_normal(u.size)
    h = 1e-6
    dE = (B.energy(u + h * d) - B.energy(u - h * d)) / (2 * h)
    assert dE == pytest.approx(r @ d, rel=1e-7)
    dr = (B.residual(u + h * d) - B.residual(u - h * d)) / (2 * h)
    assert np.abs(dr - K @ d).max() <= 1e-6 * np.abs(K @ d).max()
    assert abs(K - K.T).max() <= 1e-13 * abs(K).max()


@pytest.mark.parametrize("p", [1, 2, 3])
def test_equals_mfem_native_neo_hookean(p, rng):
    """With MFEM's volumetric term K/2 (J-1)^2 our residual and gradient are MFEM's.

    MFEM's ``HyperelasticNLFIntegrator`` takes deformed coordinates x = X + u
    (the geometry must lie in the space: curvature order = p, so X is exact).
    """
    mesh = distorted_box(2, 2, 2, curvature=p)
    fec, fes = vector_space(mesh, p)
    u = smooth_field(fes, rng, noise=0.001)
    X = node_coordinates(fes).ravel()
    E, r, K = BatchedHyperelasticity(fes, MaterialLaw.neo_hookean(MU, KAPPA, "quadratic")).residual_and_tangent(u)
    model = mfem.NeoHookeanModel(MU, KAPPA)
    integ = mfem.HyperelasticNLFIntegrator(model)
    integ.SetIntRule(integration_rule(fes))
    nlf = mfem.NonlinearForm(fes)
    nlf.AddDomainIntegrator(integ)
    x = mfem.Vector(X + u)
    y = mfem.Vector(fes.GetVSize())
    nlf.Mult(x, y)
    Km = to_scipy(nlf.GetGradientMatrix(x))
    assert abs(E - nlf.GetEnergy(x)) <= 1e-10 * abs(E)
    assert np.linalg.norm(r - y.GetDataArray()) <= 1e-10 * np.linalg.norm(r)
    assert abs(K - Km).max() <= 1e-10 * abs(K).max()


def test_inverted_element_gives_nan_residual():
    mesh = mfem.Mesh.MakeCartesian3D(1, 1, 1, mfem.Element.HEXAHEDRON, 1.0, 1.0, 1.0)
    fec, fes = vector_space(mesh, 1)
    X = node_coordinates(fes)
    u = np.zeros_like(X)
    u[:, 2] = -2.0 * X[:, 2]  # z -> -z: J = -1
    B = BatchedHyperelasticity(fes, LAWS["neo-hookean"])
    assert np.isnan(B.energy(u.ravel()))
    assert np.isnan(B.residual(u.ravel())).any()


def test_nonconforming_mesh_matches_mfem_nonlinear_form(rng):
    """On a hanging-node mesh, P^T r and P^T K P equal MFEM's NonlinearForm (true-dof) results."""
    mesh = mfem.Mesh.MakeCartesian3D(2, 2, 2, mfem.Element.HEXAHEDRON, 1.0, 1.0, 1.0)
    mesh.EnsureNCMesh()
    mesh.GeneralRefinement(mfem.intArray([0]), 1, 0)
    fec, fes = vector_space(mesh, 1)
    assert fes.GetTrueVSize() < fes.GetVSize()  # hanging nodes exist
    P = conforming_prolongation(fes)
    ut = 0.02 * rng.standard_normal(fes.GetTrueVSize())
    u = P @ ut
    B = BatchedHyperelasticity(fes, LAWS["neo-hookean"])
    E, r, K = B.residual_and_tangent(u)
    rc, Kc = B.conforming(r, K)
    nlf = mfem.NonlinearForm(fes)
    integ = HyperelasticIntegrator(LAWS["neo-hookean"])  # keep the Python director alive
    nlf.AddDomainIntegrator(integ)
    x = mfem.Vector(ut)
    y = mfem.Vector(fes.GetTrueVSize())
    nlf.Mult(x, y)
    np.testing.assert_allclose(rc, y.GetDataArray(), atol=1e-12 * np.abs(rc).max())
    Kmf = to_scipy(nlf.GetGradientMatrix(x))
    assert Kmf.shape == Kc.shape
    assert abs(Kc - Kmf).max() <= 1e-12 * abs(Kc).max()


@pytest.mark.parametrize("curved", [False, True])
@pytest.mark.parametrize("order", [1, 2, 3])
def test_node_coordinates_are_mfem_s_own_interpolation_of_the_geometry(order, curved):
    """node_coordinates (ProjectGridFunction of the mesh nodes or vertices) equals MFEM's
    projection of the identity x -> x evaluated per node (a Python coefficient), on a
    hanging-node mesh, with straight (vertices only) and curved (order-2 nodes) geometry.
    (Order 1 on a curved mesh: the vertices; order 3: the order-2 geometry at its nodes.)"""
    import mfem.ser as mfem

    mesh = mfem.Mesh.MakeCartesian3D(2, 2, 2, mfem.Element.HEXAHEDRON, 1.0, 2.0, 1.5)
    mesh.EnsureNCMesh()
    mesh.GeneralRefinement(mfem.intArray([0, 3]), 1, 0)
    if curved:
        mesh.SetCurvature(2)
        v = mesh.GetNodes().GetDataArray()
        v += 0.01 * np.sin(3.0 * v)  # a curved geometry (bent faces)

    class Identity(mfem.VectorPyCoefficient):
        def EvalValue(self, x):
            return [x[i] for i in range(len(x))]

    fec, fes = vector_space(mesh, order)
    gf = mfem.GridFunction(fes)
    gf.ProjectCoefficient(Identity(3))
    ref = np.array(gf.GetDataArray()).reshape(-1, 3)
    # the geometry (order 1 or 2) lies in every space of order >= 1 at its nodes: equal to round-off
    np.testing.assert_allclose(node_coordinates(fes), ref, rtol=0, atol=1e-13)


@pytest.mark.parametrize("ordering", ["byVDIM", "byNODES"])
@pytest.mark.parametrize("order", [1, 2])
def test_element_vdofs_equal_mfem_s_per_element_vdofs(order, ordering):
    """element_vdofs (read from the element-to-dof table at once) equals GetElementVDofs of
    every element, on a hanging-node mesh, in both orderings."""
    import mfem.ser as mfem

    from mfemcontact.fem.spaces import element_vdofs

    mesh = mfem.Mesh.MakeCartesian3D(3, 2, 2, mfem.Element.HEXAHEDRON, 1.0, 1.0, 1.0)
    mesh.EnsureNCMesh()
    mesh.GeneralRefinement(mfem.intArray([0, 5, 7]), 1, 0)
    fec = mfem.H1_FECollection(order, 3)
    fes = mfem.FiniteElementSpace(mesh, fec, 3, getattr(mfem.Ordering, ordering))
    ref = np.array([list(fes.GetElementVDofs(e)) for e in range(fes.GetNE())])
    np.testing.assert_array_equal(element_vdofs(fes), ref)
