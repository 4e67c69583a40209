"""Element kernel and batched assembly of the hyperelastic energy, residual and tangent.

The element kernel knows no material law: it builds F = I + Grad u at the
quadrature points, optionally modifies it (F-bar / B-bar), calls
:func:`mfemcontact.physics.materials.point_law` and integrates

    Pi_e = sum_q w_q W(Fbar),  r_e = dPi_e/du_e,  K_e = d2Pi_e/du_e^2.

Locking-free option at p = 1 (``KIN_FBAR``): the energy-based F-bar method,
Fbar = (J0/J)^(1/3) F with J0 = det F at the element centre.  Since the
modified energy Pi(u) = int W(Fbar(u)) dV is still a potential, the residual is
its exact gradient and the tangent is symmetric; both are linearised exactly
(including the centre-point dependence).  For the small-strain linear law the
same idea is B-bar (``KIN_BBAR``): Hbar = H + (tr H0 - tr H)/3 I.

The generalised strain of a point is (F) or (F, F0): ``S`` slots of 3x3, and
the kernel works with the stress ``s = dW/d(slots)`` and tangent
``T = d2W/d(slots)^2``.

Both assembly paths call the same compiled element kernel: the director path
(:class:`mfemcontact.fem.integrator.HyperelasticIntegrator`, one element at a time
through MFEM's ``NonlinearForm``) and the batched path (:class:`BatchedHyperelasticity`,
all elements at once, in parallel over colours of blocks of consecutive elements,
scattering straight into a CSR matrix through a precomputed position map).
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.sparse as sp

from .spaces import QuadratureData, conforming_prolongation, quadrature_data
from ..physics.materials import MaterialLaw, point_law
from ..physics.materials import _det3 as _det
from ..physics.materials import _inv3 as _inv

KIN_STANDARD = 0
KIN_FBAR = 1
KIN_BBAR = 2
# elements per block of the parallel assembly: about BLOCK_DOFS nodes' worth of elements
BLOCK_DOFS = 256


@nb.njit(cache=True)
def _strain_point(F, F0, kin, model, mu1, mu2, kappa, vol, s, T, want_tangent, sc):
    """Energy density at one point with modified kinematics; fills s (S,3,3), T (S,3,3,S,3,3).

    ``sc`` holds scratch arrays (see :func:`_scratch`).
    """
    P, A, B, AB, Fb, g, g0, Fi, Fi0, da, wk = sc
    if kin == KIN_STANDARD:
        W = point_law(F, model, mu1, mu2, kappa, vol, P, A, want_tangent, wk)
        for i in range(3):
            for j in range(3):
                s[0, i, j] = P[i, j]
        if want_tangent:
            for i in range(3):
                for j in range(3):
                    for k in range(3):
                        for l in range(3):
                            T[0, i, j, 0, k, l] = A[i, j, k, l]
        return W
    # dFbar/d(F, F0) has the structure
    #   B[iJ; 0, kL] = c0 d_ik d_JL - c1 Fm_iJ gm_kL,   B[iJ; 1, kL] = c1 Fm_iJ g0m_kL
    # F-bar:  c0 = alpha, c1 = alpha/3, Fm = F, gm = F^-T, g0m = F0^-T  (alpha = (J0/J)^(1/3))
    # B-bar:  c0 = 1, c1 = 1/3, Fm = gm = g0m = I
    # so s = B^T P and T = B^T A B need only A:Fm, Fm:A and Fm:A:Fm (O(81), not O(1458)).
    alpha = 1.0
    if kin == KIN_FBAR:
        J = _det(F)
        J0 = _det(F0)
        if not (J > 0.0 and J0 > 0.0):
            for a in range(2):
                for i in range(3):
                    for j in range(3):
                        s[a, i, j] = np.nan
            return np.nan
        _inv(F, J, Fi)
        _inv(F0, J0, Fi0)
        alpha = (J0 / J) ** (1.0 / 3.0)
        for i in range(3):
            for j in range(3):
                g[i, j] = Fi[j, i]
                g0[i, j] = Fi0[j, i]
                Fb[i, j] = alpha * F[i, j]
        c0 = alpha
        c1 = alpha / 3.0
        Fm = F
    else:  # KIN_BBAR
        tr = F[0, 0] + F[1, 1] + F[2, 2]
        tr0 = F0[0, 0] + F0[1, 1] + F0[2, 2]
        Fm = da[0]
        for i in range(3):
            for j in range(3):
                e = 1.0 if i == j else 0.0
                Fb[i, j] = F[i, j] + ((tr0 - tr) / 3.0 if i == j else 0.0)
                g[i, j] = e
                g0[i, j] = e
                Fm[i, j] = e
        c0 = 1.0
        c1 = 1.0 / 3.0
    W = point_law(Fb, model, mu1, mu2, kappa, vol, P, A, want_tangent, wk)
    PFm = 0.0
    for i in range(3):
        for j in range(3):
            PFm += P[i, j] * Fm[i, j]
    for k in range(3):
        for l in range(3):
            s[0, k, l] = c0 * P[k, l] - c1 * g[k, l] * PFm
            s[1, k, l] = c1 * g0[k, l] * PFm
    if not want_tangent:
        return W
    AF = B[0, 0, 0]  # scratch (3, 3): A:Fm
    FA = B[0, 0, 1]  # scratch (3, 3): Fm:A
    FAF = 0.0
    for k in range(3):
        for l in range(3):
            v = 0.0
            u = 0.0
            for p in range(3):
                for q in range(3):
                    v += A[k, l, p, q] * Fm[p, q]
                    u += Fm[p, q] * A[p, q, k, l]
            AF[k, l] = v
            FA[k, l] = u
    for k in range(3):
        for l in range(3):
            FAF += Fm[k, l] * AF[k, l]
    for k in range(3):
        for l in range(3):
            for m in range(3):
                for n in range(3):
                    T[0, k, l, 0, m, n] = (c0 * c0 * A[k, l, m, n] - c0 * c1 * (g[m, n] * AF[k, l] + g[k, l] * FA[m, n])
                                           + c1 * c1 * g[k, l] * g[m, n] * FAF)
                    T[0, k, l, 1, m, n] = c1 * g0[m, n] * (c0 * AF[k, l] - c1 * g[k, l] * FAF)
                    T[1, k, l, 0, m, n] = c1 * g0[k, l] * (c0 * FA[m, n] - c1 * g[m, n] * FAF)
                    T[1, k, l, 1, m, n] = c1 * c1 * g0[k, l] * g0[m, n] * FAF
    if kin == KIN_FBAR:
        # + (P:F) d2alpha + P (x) dalpha + dalpha (x) P   (P in slot 0)
        PF = 0.0
        for i in range(3):
            for j in range(3):
                PF += P[i, j] * F[i, j]
        for k in range(3):
            for l in range(3):
                da[0, k, l] = -alpha / 3.0 * g[k, l]
                da[1, k, l] = alpha / 3.0 * g0[k, l]
        for a in range(2):
            for k in range(3):
                for l in range(3):
                    for b in range(2):
                        for m in range(3):
                            for n in range(3):
                                d2 = da[a, k, l] * da[b, m, n] / alpha
                                if a == b:
                                    # d g_kl / d F_mn = -Fi[l, m] Fi[n, k]
                                    if a == 0:
                                        d2 += alpha / 3.0 * Fi[l, m] * Fi[n, k]
                                    else:
                                        d2 -= alpha / 3.0 * Fi0[l, m] * Fi0[n, k]
                                v = PF * d2
                                if a == 0:
                                    v += P[k, l] * da[b, m, n]
                                if b == 0:
                                    v += da[a, k, l] * P[m, n]
                                T[a, k, l, b, m, n] += v
    return W


@nb.njit(cache=True)
def _scratch():
    """Scratch arrays of :func:`_strain_point`: P, A, B, AB, Fbar, g, g0, Fi, Fi0, dalpha, wk."""
    return (np.empty((3, 3)), np.empty((3, 3, 3, 3)), np.empty((3, 3, 2, 3, 3)),
            np.empty((3, 3, 2, 3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),
            np.empty((3, 3)), np.empty((3, 3)), np.empty((2, 3, 3)), np.empty((6, 3, 3)))


@nb.njit(cache=True, inline="always")
def _gradients(dNdxi, q, Jinv, G, slot):
    """G[slot, J, a] = sum_m dNdxi[q, a, m] Jinv[q, m, J]  (dN/dX, transposed: contiguous in a)."""
    nd = dNdxi.shape[1]
    j00, j01, j02 = Jinv[q, 0, 0], Jinv[q, 0, 1], Jinv[q, 0, 2]
    j10, j11, j12 = Jinv[q, 1, 0], Jinv[q, 1, 1], Jinv[q, 1, 2]
    j20, j21, j22 = Jinv[q, 2, 0], Jinv[q, 2, 1], Jinv[q, 2, 2]
    for a in range(nd):
        d0, d1, d2 = dNdxi[q, a, 0], dNdxi[q, a, 1], dNdxi[q, a, 2]
        G[slot, 0, a] = d0 * j00 + d1 * j10 + d2 * j20
        G[slot, 1, a] = d0 * j01 + d1 * j11 + d2 * j21
        G[slot, 2, a] = d0 * j02 + d1 * j12 + d2 * j22


@nb.njit(cache=True, inline="always")
def _deformation_gradient(ue, G, slot, F):
    """F = I + sum_a u_a (x) G_a, with ue component-major (c * nd + a)."""
    nd = G.shape[2]
    for i in range(3):
        for j in range(3):
            v = 1.0 if i == j else 0.0
            for a in range(nd):
                v += ue[i * nd + a] * G[slot, j, a]
            F[i, j] = v


@nb.njit(cache=True)
def element_workspace(nd):
    """Scratch arrays of :func:`element_kernel` for elements with ``nd`` dofs per component."""
    return (np.empty((2, 3, nd)), np.empty((3, 3)), np.empty((3, 3)), np.empty((2, 3, 3)),
            np.empty((2, 3, 3, 2, 3, 3)), np.empty((2, 3, 3, 3, nd)), _scratch())


@nb.njit(cache=True)
def element_kernel(dNdxi, weights, Jinv, detJ, dNdxi_c, Jinv_c, ue,
                   kin, model, mu1, mu2, kappa, vol, want, re, Ke, ws):
    """Energy of one element; fills re (3 nd) if want >= 1 and Ke (3 nd, 3 nd) if want >= 2.

    dNdxi (nq, nd, 3), weights (nq), Jinv (nq, 3, 3), detJ (nq), dNdxi_c (nd, 3),
    Jinv_c (3, 3), ue (3 nd) component-major, ws from :func:`element_workspace`.
    Returns NaN if a point is inverted.
    """
    nq, nd = dNdxi.shape[0], dNdxi.shape[1]
    S = 1 if kin == KIN_STANDARD else 2
    n = 3 * nd
    if want >= 1:
        for i in range(n):
            re[i] = 0.0
    if want >= 2:
        for i in range(n):
            for j in range(n):
                Ke[i, j] = 0.0
    G, F, F0, s, T, TG, sc = ws
    P = sc[0]
    A = sc[1]
    wk = sc[10]
    if S == 2:
        nd_c = dNdxi_c.shape[0]
        for a in range(nd_c):
            d0, d1, d2 = dNdxi_c[a, 0], dNdxi_c[a, 1], dNdxi_c[a, 2]
            for j in range(3):
                G[1, j, a] = d0 * Jinv_c[0, j] + d1 * Jinv_c[1, j] + d2 * Jinv_c[2, j]
        _deformation_gradient(ue, G, 1, F0)
    energy = 0.0
    for q in range(nq):
        _gradients(dNdxi, q, Jinv, G, 0)
        _deformation_gradient(ue, G, 0, F)
        w = weights[q] * detJ[q]
        if S == 1:
            W = point_law(F, model, mu1, mu2, kappa, vol, P, A, want >= 2, wk)
        else:
            W = _strain_point(F, F0, kin, model, mu1, mu2, kappa, vol, s, T, want >= 2, sc)
        energy += w * W
        if want >= 1:
            if S == 1:
                for c in range(3):
                    p0, p1, p2 = w * P[c, 0], w * P[c, 1], w * P[c, 2]
                    for a in range(nd):
                        re[c * nd + a] += p0 * G[0, 0, a] + p1 * G[0, 1, a] + p2 * G[0, 2, a]
            else:
                for a_s in range(S):
                    for c in range(3):
                        p0, p1, p2 = w * s[a_s, c, 0], w * s[a_s, c, 1], w * s[a_s, c, 2]
                        for a in range(nd):
                            re[c * nd + a] += p0 * G[a_s, 0, a] + p1 * G[a_s, 1, a] + p2 * G[a_s, 2, a]
        if want >= 2:
            # TG[s, c, J, k, b] = w sum_{t, L} T[s, c, J, t, k, L] G[t, L, b]  (upper blocks k >= c)
            if S == 1:
                for c in range(3):
                    for j in range(3):
                        for k in range(c, 3):
                            t0, t1, t2 = w * A[c, j, k, 0], w * A[c, j, k, 1], w * A[c, j, k, 2]
                            for b in range(nd):
                                TG[0, c, j, k, b] = t0 * G[0, 0, b] + t1 * G[0, 1, b] + t2 * G[0, 2, b]
                # Ke[c a, k b] += sum_J G[J, a] TG[c, J, k, b]; symmetric: upper blocks, then mirror
                for c in range(3):
                    for a in range(nd):
                        row = c * nd + a
                        g0, g1, g2 = G[0, 0, a], G[0, 1, a], G[0, 2, a]
                        for k in range(c, 3):
                            col = k * nd
                            for b in range(nd):
                                Ke[row, col + b] += (g0 * TG[0, c, 0, k, b] + g1 * TG[0, c, 1, k, b]
                                                     + g2 * TG[0, c, 2, k, b])
            else:
                for a_s in range(S):
                    for c in range(3):
                        for j in range(3):
                            for k in range(c, 3):
                                for b in range(nd):
                                    TG[a_s, c, j, k, b] = 0.0
                                for t in range(S):
                                    t0 = w * T[a_s, c, j, t, k, 0]
                                    t1 = w * T[a_s, c, j, t, k, 1]
                                    t2 = w * T[a_s, c, j, t, k, 2]
                                    for b in range(nd):
                                        TG[a_s, c, j, k, b] += t0 * G[t, 0, b] + t1 * G[t, 1, b] + t2 * G[t, 2, b]
                for c in range(3):
                    for a in range(nd):
                        row = c * nd + a
                        for k in range(c, 3):
                            col = k * nd
                            for a_s in range(S):
                                g0, g1, g2 = G[a_s, 0, a], G[a_s, 1, a], G[a_s, 2, a]
                                for b in range(nd):
                                    Ke[row, col + b] += (g0 * TG[a_s, c, 0, k, b] + g1 * TG[a_s, c, 1, k, b]
                                                         + g2 * TG[a_s, c, 2, k, b])
    if want >= 2:
        # lower triangle from the upper one (exact symmetry)
        for i in range(n):
            for j in range(i):
                Ke[i, j] = Ke[j, i]
    return energy


@nb.njit(cache=True, parallel=True)
def _batched(color_ptr, color_blocks, block_ptr, dNdxi, weights, Jinv, detJ, dNdxi_c, Jinv_c, vdofs, u,
             kin, model, mu1, mu2, kappa, vol, want, energies, residual, data, pos, n_chunks):
    """Assemble all elements: colour by colour, the blocks of a colour in parallel.

    The material parameters model, mu1, mu2, kappa, vol are per-element arrays (ne,).

    Block b is the run of consecutive elements block_ptr[b] .. block_ptr[b + 1] - 1, assembled
    in order by one thread (neighbouring elements share rows of the CSR data: cache reuse);
    blocks of one colour share no dof.
    """
    n = vdofs.shape[1]
    nd = dNdxi.shape[1]
    for c in range(color_ptr.shape[0] - 1):
        start, stop = color_ptr[c], color_ptr[c + 1]
        nch = min(n_chunks, stop - start)
        for chunk in nb.prange(nch):
            # one workspace per chunk: no allocation per element
            ws = element_workspace(nd)
            ue = np.empty(n)
            re = np.empty(n)
            Ke = np.empty((n, n) if want >= 2 else (1, 1))
            lo = start + (stop - start) * chunk // nch
            hi = start + (stop - start) * (chunk + 1) // nch
            for ib in range(lo, hi):
                blk = color_blocks[ib]
                for e in range(block_ptr[blk], block_ptr[blk + 1]):
                    for i in range(n):
                        ue[i] = u[vdofs[e, i]]
                    energies[e] = element_kernel(dNdxi, weights, Jinv[e], detJ[e], dNdxi_c, Jinv_c[e],
                                                 ue, kin, model[e], mu1[e], mu2[e], kappa[e], vol[e],
                                                 want, re, Ke, ws)
                    if want >= 1:
                        for i in range(n):
                            residual[vdofs[e, i]] += re[i]
                    if want >= 2:
                        if pos.shape[2] == n:
                            for i in range(n):
                                for j in range(n):
                                    data[pos[e, i, j]] += Ke[i, j]
                        else:  # node-blocked map: columns 3 m + k are adjacent in every CSR row
                            for i in range(n):
                                for b in range(nd):
                                    p = pos[e, i, b]
                                    data[p] += Ke[i, b]
                                    data[p + 1] += Ke[i, nd + b]
                                    data[p + 2] += Ke[i, 2 * nd + b]


@nb.njit(cache=True)
def _greedy_colouring(vdofs, n_vdofs, block_ptr):
    """Colour blocks of elements so that no two blocks of a colour share a dof (greedy).

    Returns the colour of every block, or an empty array if more than 64 colours are needed.
    """
    n = vdofs.shape[1]
    n_blocks = block_ptr.shape[0] - 1
    colour = np.full(n_blocks, -1, dtype=np.int64)
    # element-colours seen per dof, as a bit mask of up to 64 colours
    used = np.zeros(n_vdofs, dtype=np.uint64)
    for blk in range(n_blocks):
        mask = np.uint64(0)
        for e in range(block_ptr[blk], block_ptr[blk + 1]):
            for i in range(n):
                mask |= used[vdofs[e, i]]
        c = 0
        while c < 64 and (mask >> np.uint64(c)) & np.uint64(1):
            c += 1
        if c == 64:
            return np.empty(0, dtype=np.int64)
        colour[blk] = c
        bit = np.uint64(1) << np.uint64(c)
        for e in range(block_ptr[blk], block_ptr[blk + 1]):
            for i in range(n):
                used[vdofs[e, i]] |= bit
    return colour


@nb.njit(cache=True, parallel=True)
def _positions(vdofs, indptr, indices, pos):
    ne, n = vdofs.shape
    m = pos.shape[2]
    for e in nb.prange(ne):
        for i in range(n):
            r = vdofs[e, i]
            lo0 = indptr[r]
            hi0 = indptr[r + 1]
            for j in range(m):
                col = vdofs[e, j]
                lo, hi = lo0, hi0
                while lo < hi:  # binary search in the sorted row
                    mid = (lo + hi) // 2
                    if indices[mid] < col:
                        lo = mid + 1
                    else:
                        hi = mid
                pos[e, i, j] = lo


def kinematics_code(law: MaterialLaw, locking: str) -> int:
    """Kinematic modifier for a law and a locking option (``"none"`` or ``"fbar"``)."""
    if locking == "none":
        return KIN_STANDARD
    if locking == "fbar":
        return KIN_BBAR if law.is_linear else KIN_FBAR
    raise ValueError(f"locking = {locking!r}: allowed 'none' or 'fbar'")


class BatchedHyperelasticity:
    """Energy, residual and CSR tangent of the hyperelastic body, all elements at once.

    Works on the full vdof vector of ``fes`` (the displacement, m).  On a
    nonconforming mesh, :meth:`conforming` maps the results to true dofs with
    MFEM's conforming prolongation P (r_c = P^T r, K_c = P^T K P).

    ``law`` is one :class:`MaterialLaw` for the whole body, or a sequence of laws
    with ``material_index`` (ne,) giving the law of each element (regions of their
    own material; all linear or all hyperelastic).  The kernel reads the
    parameters of element e from per-element arrays either way.
    """

    def __init__(self, fes, law, locking: str = "none", int_order: int | None = None,
                 material_index=None):
        self.fes = fes
        self.laws = (law,) if isinstance(law, MaterialLaw) else tuple(law)
        self.law = self.laws[0]
        if len({m.is_linear for m in self.laws}) > 1:
            raise ValueError("the laws of one body must be all linear or all hyperelastic")
        self.kin = kinematics_code(self.law, locking)
        self.qd: QuadratureData = quadrature_data(fes, int_order)
        ne = self.qd.n_elements
        idx = np.zeros(ne, dtype=np.int64) if material_index is None else \
            np.asarray(material_index, dtype=np.int64)
        if idx.shape != (ne,) or (idx.size and (idx.min() < 0 or idx.max() >= len(self.laws))):
            raise ValueError(f"material_index must be ({ne},) with entries in [0, {len(self.laws)})")
        self.material_index = idx
        codes = [m.codes for m in self.laws]
        self.element_codes = tuple(
            np.array([c[k] for c in codes], dtype=np.int64 if k in (0, 4) else float)[idx]
            for k in range(5))  # model, mu1, mu2, kappa, vol of every element
        self.n = fes.GetVSize()
        vd = self.qd.vdofs
        # blocks of consecutive elements (MFEM orders elements along a space-filling curve on
        # Cartesian meshes and keeps refinement children together), coloured; smaller blocks
        # if more than 64 colours would be needed
        ne = vd.shape[0]
        block = max(1, BLOCK_DOFS // (vd.shape[1] // 3))
        while True:
            self.block_ptr = np.minimum(np.arange(0, ne + block, block, dtype=np.int64), ne)
            self.block_ptr = np.unique(self.block_ptr)
            colour = _greedy_colouring(vd, self.n, self.block_ptr)
            if colour.size or block == 1:
                break
            block = max(1, block // 2)
        if not colour.size:
            raise RuntimeError("more than 64 element colours")
        self.color_blocks = np.argsort(colour, kind="stable").astype(np.int64)
        self.color_ptr = np.concatenate([[0], np.cumsum(np.bincount(colour))]).astype(np.int64)
        # sparsity pattern and position map
        ne, m = vd.shape
        rows = np.repeat(vd, m, axis=1).ravel()
        cols = np.tile(vd, (1, m)).ravel()
        pattern = sp.csr_matrix((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(self.n, self.n))
        pattern.sum_duplicates()
        pattern.sort_indices()
        idx_t = np.int64 if pattern.nnz >= 2**31 else np.int32  # 4 bytes per entry while they fit
        self.indptr = pattern.indptr.astype(idx_t)
        self.indices = pattern.indices.astype(idx_t)
        # position map pos[e, i, j] of Ke[i, j] in the CSR data; with MFEM's byVDIM numbering
        # (vdof 3 node + k) only the k = 0 columns are stored: the other two follow it
        nd = m // 3
        blocked = m == 3 * nd and all(np.array_equal(vd[:, k * nd:(k + 1) * nd], vd[:, :nd] + k)
                                      for k in range(1, 3))
        self.pos = np.empty((ne, m, nd if blocked else m),
                            dtype=np.int64 if pattern.nnz >= 2**31 else np.int32)
        _positions(vd, self.indptr, self.indices, self.pos)
        self.P = conforming_prolongation(fes)

    def _run(self, u, want):
        qd = self.qd
        u = np.ascontiguousarray(u, dtype=float)
        if u.shape != (self.n,):
            raise ValueError(f"u has shape {u.shape}, expected ({self.n},)")
        energies = np.empty(qd.n_elements)
        residual = np.zeros(self.n if want >= 1 else 1)
        data = np.zeros(self.indices.size if want >= 2 else 1)
        _batched(self.color_ptr, self.color_blocks, self.block_ptr, qd.dNdxi, qd.weights, qd.Jinv, qd.detJ,
                 qd.dNdxi_c, qd.Jinv_c, qd.vdofs, u, self.kin, *self.element_codes, want,
                 energies, residual, data, self.pos, 4 * nb.get_num_threads())
        return energies, residual, data

    def energy(self, u) -> float:
        """Total stored energy, J."""
        return float(self._run(u, 0)[0].sum())

    def residual(self, u) -> np.ndarray:
        """Internal force dPi/du, N (NaN entries if an element is inverted)."""
        return self._run(u, 1)[1]

    def residual_and_tangent(self, u):
        """(energy J, residual N, tangent N/m as scipy CSR) in one pass."""
        e, r, data = self._run(u, 2)
        return float(e.sum()), r, self._matrix(data)

    def residual_and_tangent_data(self, u):
        """(energy J, residual N, tangent values N/m on the fixed pattern ``indptr``/``indices``)."""
        e, r, data = self._run(u, 2)
        return float(e.sum()), r, data

    def _matrix(self, data) -> sp.csr_matrix:
        """CSR matrix on the fixed pattern (no O(nnz) format check on every assembly)."""
        if not hasattr(self, "_pattern"):
            self._pattern = sp.csr_matrix((np.zeros(self.indices.size), self.indices, self.indptr),
                                          shape=(self.n, self.n))
        return self._pattern._with_data(data, copy=False)

    def conforming(self, r=None, K=None):
        """Restrict a residual and/or tangent to true dofs (identity on conforming meshes)."""
        if self.P is None:
            return r, K
        Pt = self.P.T.tocsr()
        return (None if r is None else Pt @ r), (None if K is None else (Pt @ K @ self.P).tocsr())
