"""``HyperelasticIntegrator``: the hyperelastic energy as an MFEM nonlinear form integrator.

The unknown is the displacement u (m) on an H1 vector space; MFEM's
``NonlinearForm`` calls back into Python once per element, and the element
work is done by the compiled kernel shared with the batched path
(:func:`mfemcontact.fem.assembly.element_kernel`).  This path is slow on large
meshes (one Python callback per element) and serves as the test oracle and for
use inside MFEM's own solvers.
"""

from __future__ import annotations

import mfem.ser as mfem
import numpy as np

from .assembly import element_kernel, element_workspace, kinematics_code
from .spaces import centre_rule
from ..physics.materials import MaterialLaw


class HyperelasticIntegrator(mfem.PyNonlinearFormIntegrator):
    """Element energy, residual and tangent of W(F) with F = I + Grad u.

    ``locking = "fbar"`` selects the F-bar (B-bar for the linear law)
    formulation; ``int_order`` the Gauss rule order (default 2p + 1).
    """

    def __init__(self, law: MaterialLaw, locking: str = "none", int_order: int | None = None):
        super().__init__()
        self.law = law
        self.kin = kinematics_code(law, locking)
        self.int_order = int_order
        self._cache = {}

    def _rule_data(self, el):
        key = (el.GetGeomType(), el.GetOrder(), el.GetDof())
        if key not in self._cache:
            order = self.int_order if self.int_order is not None else 2 * el.GetOrder() + 1
            ir = mfem.IntRules.Get(el.GetGeomType(), order)
            irc = centre_rule(el.GetGeomType())
            nd = el.GetDof()
            ds = mfem.DenseMatrix(nd, 3)
            dN = np.empty((ir.GetNPoints(), nd, 3))
            for q in range(ir.GetNPoints()):
                el.CalcDShape(ir.IntPoint(q), ds)
                dN[q] = ds.GetDataArray()
            el.CalcDShape(irc.IntPoint(0), ds)
            dNc = ds.GetDataArray().copy()
            w = np.array([ir.IntPoint(q).weight for q in range(ir.GetNPoints())])
            self._cache[key] = (ir, irc, dN, w, dNc)
        return self._cache[key]

    def _element(self, el, Tr, elfun, want):
        ir, irc, dN, w, dNc = self._rule_data(el)
        nq = ir.GetNPoints()
        Jinv = np.empty((nq, 3, 3))
        detJ = np.empty(nq)
        for q in range(nq):
            Tr.SetIntPoint(ir.IntPoint(q))
            Jm = Tr.Jacobian().GetDataArray()
            Jinv[q] = np.linalg.inv(Jm)
            detJ[q] = np.linalg.det(Jm)
        Tr.SetIntPoint(irc.IntPoint(0))
        Jinv_c = np.linalg.inv(Tr.Jacobian().GetDataArray())
        ue = np.array(elfun.GetDataArray(), copy=True)
        n = ue.size
        re = np.empty(n)
        Ke = np.empty((n, n) if want >= 2 else (1, 1))
        energy = element_kernel(dN, w, Jinv, detJ, dNc, Jinv_c, ue, self.kin, *self.law.codes,
                                want, re, Ke, element_workspace(dN.shape[1]))
        return energy, re, Ke

    def GetElementEnergy(self, el, Tr, elfun):
        return float(self._element(el, Tr, elfun, 0)[0])

    def AssembleElementVector(self, el, Tr, elfun, elvect):
        _, re, _ = self._element(el, Tr, elfun, 1)
        elvect.SetSize(re.size)
        elvect.GetDataArray()[:] = re

    def AssembleElementGrad(self, el, Tr, elfun, elmat):
        _, _, Ke = self._element(el, Tr, elfun, 2)
        n = Ke.shape[0]
        elmat.SetSize(n)
        elmat.GetDataArray()[:, :] = Ke
