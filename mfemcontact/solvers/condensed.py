"""The condensed Newton system of the contact problem: displacements and w only.

On a rigid plane every nodal contact law acts on one node: the multipliers
tau_p = (lambda_T,x, lambda_T,y, -lambda_N) of contact node p enter the
momentum rows of that node only, as the force A_p tau_p (A_p its current
tributary area), and its three law rows (scaled by A0_p in the full system)

    E_p dtau_p + G_p du_p = -C_p        (E = dC/dtau, G = dC/du_p, 3 x 3)

involve only the node's own displacement.  So the multipliers are eliminated
node by node, exactly.  The momentum rows of node p give
dtau_p = -(R_p + K_p du) / A_p (K_p: the node's rows of the tangent at fixed
multipliers, R_p its residual); substituted into the law rows, they replace
the node's momentum rows by

    (-E_p K_p + A_p G_p S_p) du = E_p R_p - A_p C_p        (S_p: node p's dofs).

An open node (E = I, G = 0) keeps its momentum rows with the known traction;
an active or sticking node (E row 0) gets the constraint row A_p rho du = ...
on its own dof; a slipping node a local combination of its three rows.  The
result has the sparsity pattern of the displacement tangent (rows of one node
share their columns), whatever the contact and stick/slip sets, so the
pattern, the maps and a factorisation's analysis are made once per mesh.
After the solve the multipliers are recovered from the original rows of the
contact nodes.  A component held at zero (u_y on the symmetry plane) has the
law lambda_T,y = 0 and no momentum row: its increment is known (-C).

Everything per mesh is precomputed (:class:`CondensedSystem`): the reduced
pattern of Q^T (K + K_c) Q (Q: vdofs -> [free dofs, w], hanging-node
prolongation included), a sparse map from the data of the vdof tangent to
the reduced data, a scatter list for the tributary-area term K_c = t dA/du,
and the contact rows.  An iteration fills values in place (numba) and builds
no sparse structure.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.sparse as sp

# -- numba kernels ------------------------------------------------------------------------


@nb.njit(cache=True)
def _find(indptr, indices, row, col):
    """Position of (row, col) in a CSR pattern with sorted rows, -1 if absent."""
    lo, hi = indptr[row], indptr[row + 1]
    end = hi
    while lo < hi:
        mid = (lo + hi) // 2
        if indices[mid] < col:
            lo = mid + 1
        else:
            hi = mid
    if lo < end and indices[lo] == col:
        return lo
    return -1


@nb.njit(cache=True)
def _gather_map(S_indptr, S_indices, Q_indptr, Q_indices, Q_data, R_indptr, R_indices,
                counts, G_indptr, G_cols, G_w, fill):
    """Map data of the vdof matrix S to the reduced matrix Q^T S Q (pattern R).

    Pass 1 (fill False) counts the sources of every reduced entry; pass 2 writes
    the CSR map G (rows: reduced positions; cols: positions in S; weights).
    """
    n = S_indptr.shape[0] - 1
    cursor = G_indptr[:-1].copy() if fill else G_indptr[:1].copy()
    missing = 0
    for i in range(n):
        for qa in range(Q_indptr[i], Q_indptr[i + 1]):
            a = Q_indices[qa]
            wa = Q_data[qa]
            for k in range(S_indptr[i], S_indptr[i + 1]):
                j = S_indices[k]
                for qb in range(Q_indptr[j], Q_indptr[j + 1]):
                    b = Q_indices[qb]
                    t = _find(R_indptr, R_indices, a, b)
                    if t < 0:
                        missing += 1
                        continue
                    if fill:
                        c = cursor[t]
                        G_cols[c] = k
                        G_w[c] = wa * Q_data[qb]
                        cursor[t] = c + 1
                    else:
                        counts[t] += 1
    return missing


@nb.njit(cache=True, parallel=True)
def _csr_matvec(indptr, cols, w, x, out):
    for r in nb.prange(indptr.shape[0] - 1):
        s = 0.0
        for k in range(indptr[r], indptr[r + 1]):
            s += w[k] * x[cols[k]]
        out[r] = s


@nb.njit(cache=True)
def _scatter_list(face_nodes, face_dofs, lump_indptr, lump_rows, lump_w, Q_indptr, Q_indices, Q_data,
                  rix, R_indptr, R_indices, out_pos, out_node, out_comp, out_src, out_w, fill):
    """Entries of K_c = Q^T T dA Q: data[pos] += w * t[node, comp] * dAf.flat[src]."""
    nf, m = face_nodes.shape
    k = 0
    missing = 0
    for f in range(nf):
        for i in range(m):
            q = face_nodes[f, i]
            for li in range(lump_indptr[q], lump_indptr[q + 1]):
                p = lump_rows[li]
                lw = lump_w[li]
                for b in range(m):
                    for kk in range(3):
                        v = 3 * face_dofs[f, b] + kk
                        src = ((f * m + i) * m + b) * 3 + kk
                        for qb in range(Q_indptr[v], Q_indptr[v + 1]):
                            col = Q_indices[qb]
                            for c in range(3):
                                r = rix[p, c]
                                if r < 0:
                                    continue
                                pos = _find(R_indptr, R_indices, r, col)
                                if pos < 0:
                                    missing += 1
                                    continue
                                if fill:
                                    out_pos[k] = pos
                                    out_node[k] = p
                                    out_comp[k] = c
                                    out_src[k] = src
                                    out_w[k] = lw * Q_data[qb]
                                k += 1
    return k, missing


@nb.njit(cache=True)
def _add_area_term(c_pos, c_node, c_comp, c_src, c_w, t, dAf, out):
    """out[pos] += w t[node, comp] dAf.flat[src] (serial: entries collide)."""
    for k in range(c_pos.shape[0]):
        out[c_pos[k]] += c_w[k] * t[c_node[k], c_comp[k]] * dAf[c_src[k]]


@nb.njit(cache=True)
def _replace_rows(indptr, indices, data, rix, row_len, E, G, A, orig):
    """Replace the momentum rows of every contact node by its eliminated law rows.

    ``orig`` (n_c, 3, L_max) receives the original rows (for the recovery).
    """
    n_c = rix.shape[0]
    new = np.empty((3, orig.shape[2]))
    for p in range(n_c):
        L = row_len[p]
        for c in range(3):
            r = rix[p, c]
            if r >= 0:
                s = indptr[r]
                for k in range(L):
                    orig[p, c, k] = data[s + k]
        for c in range(3):
            r = rix[p, c]
            if r < 0:
                continue
            for k in range(L):
                v = 0.0
                for c2 in range(3):
                    if rix[p, c2] >= 0:
                        v -= E[p, c, c2] * orig[p, c2, k]
                new[c, k] = v
            for c2 in range(3):
                r2 = rix[p, c2]
                if r2 >= 0 and G[p, c, c2] != 0.0:  # at the column of the node's own dof r2
                    new[c, _find(indptr, indices, r, r2) - indptr[r]] += A[p] * G[p, c, c2]
        for c in range(3):
            r = rix[p, c]
            if r >= 0:
                s = indptr[r]
                for k in range(L):
                    data[s + k] = new[c, k]


@nb.njit(cache=True)
def _row_products(indptr, indices, rix, row_len, orig, du, out):
    """out[p, c] = (original row of node p, comp c) . du."""
    for p in range(rix.shape[0]):
        for c in range(3):
            r = rix[p, c]
            if r < 0:
                continue
            s = indptr[r]
            v = 0.0
            for k in range(row_len[p]):
                v += orig[p, c, k] * du[indices[s + k]]
            out[p, c] = v


# -- the per-mesh system --------------------------------------------------------------------


class ReducedMatrix:
    """The tangent Q^T K Q on the unknowns, filled from the vdof tangent's values in place.

    ``Q`` (vdofs x unknowns, scipy CSR) maps the unknowns to the vdofs (the hanging-node
    prolongation, the Dirichlet restriction, a rigid translation).  The pattern and the map
    G from the values of the vdof tangent (pattern ``hyper.indptr``/``hyper.indices``) to the
    reduced values are built once: ``fill(K_data)`` is one parallel sparse product, no
    sparse structure.
    """

    def __init__(self, hyper, Q: sp.csr_matrix):
        Q = Q.tocsr()
        Q.sort_indices()
        self.Q = Q
        self.n = Q.shape[1]
        S1 = sp.csr_matrix((np.ones(hyper.indices.size, dtype=np.float32), hyper.indices, hyper.indptr),
                           shape=(hyper.n, hyper.n))
        Qb = sp.csr_matrix((np.ones(Q.nnz, dtype=np.float32), Q.indices, Q.indptr), shape=Q.shape)
        pat = (Qb.T.tocsr() @ S1 @ Qb).tocsr()
        del S1, Qb
        pat.sum_duplicates()
        pat.sort_indices()
        idx_t = np.int64 if pat.nnz >= 2**31 else np.int32  # 4 bytes per index while they fit
        self.indptr = pat.indptr.astype(idx_t)
        self.indices = pat.indices.astype(idx_t)
        del pat
        self.nnz = self.indices.size
        Qi, Qj = Q.indptr.astype(np.int64), Q.indices.astype(np.int64)
        counts = np.zeros(self.nnz, dtype=np.int64)
        miss = _gather_map(hyper.indptr, hyper.indices, Qi, Qj, Q.data, self.indptr, self.indices, counts,
                           np.zeros(1, dtype=np.int64), np.empty(0, np.int64), np.empty(0), False)
        if miss:
            raise RuntimeError(f"{miss} tangent entries outside the reduced pattern")
        total = int(counts.sum())
        self.G_indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64 if total >= 2**31 else np.int32)
        self.G_cols = np.empty(total, dtype=np.int64 if hyper.indices.size >= 2**31 else np.int32)
        G_w = np.empty(total)
        _gather_map(hyper.indptr, hyper.indices, Qi, Qj, Q.data, self.indptr, self.indices, counts,
                    self.G_indptr, self.G_cols, G_w, True)
        # the weights are products of prolongation entries (1, 1/2, 1/4, ... at p = 1; dyadic
        # at p = 2 too): kept in float32 when that is exact (the products are then unchanged)
        w32 = G_w.astype(np.float32)
        self.G_w = w32 if np.array_equal(w32.astype(np.float64), G_w) else G_w
        del G_w, w32
        self._template = None


    def fill(self, K_data) -> np.ndarray:
        """Reduced values Q^T K Q from the vdof tangent's values (a new array)."""
        out = np.empty(self.nnz)
        _csr_matvec(self.G_indptr, self.G_cols, self.G_w, K_data, out)
        return out

    def matrix_with(self, data) -> sp.csr_matrix:
        """The reduced CSR matrix with these values (the pattern arrays are shared)."""
        if self._template is None:
            self._template = sp.csr_matrix((np.zeros(self.nnz), self.indices, self.indptr),
                                           shape=(self.n, self.n))
        return self._template._with_data(data, copy=False)


class CondensedJacobian:
    """The Newton matrix of one iterate in condensed form; ``expand`` gives the full step.

    ``matrix`` is the reduced (n_u + 1) x (n_u + 1) CSR matrix on the fixed pattern;
    ``rhs(r)`` the reduced right-hand side of the full residual r (the Newton
    step solves J dx = -r); ``expand(du, r)`` the full increment dx from the
    reduced solution.
    """

    def __init__(self, system: "CondensedSystem", data, E, A, orig):
        self.system = system
        self.matrix = system.matrix_with(data)
        self.E, self.A, self.orig = E, A, orig

    def _laws(self, r):
        """(R_u on reduced dofs, C (n_c, 3) in comps x, y, z) from the full residual r."""
        s, pr = self.system, self.system.prob
        o = pr.block_offsets
        Ru = np.concatenate([r[:o[1]], r[o[3]:o[4]]])
        C = np.zeros((pr.n_c, 3))
        C[:, 2] = r[o[1]:o[2]] / s.A0
        if pr.has_T:
            C[:, :2] = r[o[2]:o[3]].reshape(-1, 2) / s.A0[:, None]
        return Ru, C

    def rhs(self, r) -> np.ndarray:
        s = self.system
        Ru, C = self._laws(r)
        b = -Ru
        rix, F = s.rix, s.rix >= 0
        RF = np.where(F, Ru[np.maximum(rix, 0)], 0.0)          # (n_c, 3)
        CX = np.where(F, 0.0, C) * s.law_comp                   # known increments -C_X
        rows = (np.einsum("pij,pj->pi", self.E, RF) - self.A[:, None] * C
                + self.A[:, None] * np.einsum("pij,pj->pi", self.E, CX))
        b[rix[F]] = rows[F]
        return b

    def expand(self, du, r) -> np.ndarray:
        s, pr = self.system, self.system.prob
        Ru, C = self._laws(r)
        Kdu = np.zeros((pr.n_c, 3))
        _row_products(s.indptr, s.indices, s.rix, s.row_len, self.orig, du, Kdu)
        rix, F = s.rix, s.rix >= 0
        RF = np.where(F, Ru[np.maximum(rix, 0)], 0.0)
        dtau = np.where(F, -(RF + Kdu) / self.A[:, None], -C)
        o = pr.block_offsets
        dx = np.empty(pr.size)
        dx[:o[1]] = du[:pr.n_u]
        dx[o[1]:o[2]] = -dtau[:, 2]
        if pr.has_T:
            dx[o[2]:o[3]] = dtau[:, :2].ravel()
        dx[o[3]] = du[pr.n_u]
        return dx


class CondensedSystem:
    """Per-mesh maps of the condensed Newton system of a :class:`ContactProblem`."""

    def __init__(self, prob):
        self.prob = prob
        body, s = prob.body, prob.surface
        hyper = body.hyper
        Q = prob.M_full.tocsr()
        Q.sort_indices()
        self.n = Q.shape[1]
        # reduced dof of every component of every contact node (-1: held fixed)
        rix = -np.ones((prob.n_c, 3), dtype=np.int64)
        for c in range(3):
            v = s.vdofs[:, c]
            nnz = np.diff(Q.indptr)[v]
            if np.any(nnz > 1):
                raise NotImplementedError("a contact node dof is not a single reduced unknown")
            has = nnz == 1
            rix[has, c] = Q.indices[Q.indptr[v[has]]]
            if np.any(np.abs(Q.data[Q.indptr[v[has]]] - 1.0) > 1e-12):
                raise NotImplementedError("a contact node dof is not its own unknown")
        if np.any(rix[:, 2] < 0):
            raise NotImplementedError("a contact node has its normal displacement held fixed")
        # comps whose law acts (frictionless: only the normal law)
        self.law_comp = np.zeros((1, 3))
        self.law_comp[0, 2] = 1.0
        if prob.has_T:
            self.law_comp[0, :2] = 1.0
            fixed_T = rix[:, :2] < 0
            if np.any(fixed_T & ~prob.constrained_T):
                raise NotImplementedError("a fixed tangential dof without the zero-traction law")
        else:
            rix[:, :2] = -1  # no tangential law: those rows stay momentum rows
        self.rix = rix
        self.A0 = prob.A0
        # -- reduced pattern: Q^T S Q -------------------------------------------------
        lump = s.lump if s.lump is not None else sp.identity(s.n, format="csr")
        lumpT = lump.T.tocsr()  # rows: surface nodes (all), cols: contact nodes
        lumpT.sort_indices()
        # the area term t dA/du needs no entries of its own: node p and a node b of a face
        # around p share an element, and for a hanging face node q with master p the row of p
        # in Q^T K Q holds the row of q (the scatter list below checks every entry)
        self.reduced = red = ReducedMatrix(hyper, Q)
        self.indptr, self.indices, self.nnz = red.indptr, red.indices, red.nnz
        # the rows of one contact node must share their columns
        lens = np.diff(self.indptr)
        self.row_len = np.zeros(prob.n_c, dtype=np.int64)
        for p in range(prob.n_c):
            rs = rix[p][rix[p] >= 0]
            L = lens[rs]
            if np.any(L != L[0]) or any(not np.array_equal(self.indices[self.indptr[rs[0]]:self.indptr[rs[0] + 1]],
                                                           self.indices[self.indptr[r]:self.indptr[r + 1]])
                                        for r in rs[1:]):
                raise NotImplementedError("the rows of a contact node do not share their columns")
            self.row_len[p] = L[0]
        # -- scatter list of the area term --------------------------------------------
        args = (s.face_nodes.astype(np.int64), s.face_dofs.astype(np.int64), lumpT.indptr.astype(np.int64),
                lumpT.indices.astype(np.int64), lumpT.data.astype(float), Q.indptr.astype(np.int64),
                Q.indices.astype(np.int64), Q.data, rix, self.indptr, self.indices)
        e64, e = np.empty(0, np.int64), np.empty(0)
        count, miss = _scatter_list(*args, e64, e64, e64, e64, e, False)
        if miss:
            raise RuntimeError(f"{miss} area-term entries outside the reduced pattern")
        i_t = np.int64 if max(self.nnz, s.face_nodes.size) >= 2**31 else np.int32
        self.c_pos = np.empty(count, i_t)
        self.c_node = np.empty(count, i_t)
        self.c_comp = np.empty(count, i_t)
        self.c_src = np.empty(count, i_t)
        self.c_w = np.empty(count)
        _scatter_list(*args, self.c_pos, self.c_node, self.c_comp, self.c_src, self.c_w, True)
        self.L_max = int(self.row_len.max()) if prob.n_c else 0


    def matrix_with(self, data) -> sp.csr_matrix:
        return self.reduced.matrix_with(data)

    def jacobian(self, K_data, t, dAf, E, G, A) -> CondensedJacobian:
        """Condensed Newton matrix from the vdof tangent data, tractions t (n_c, 3), dA/dx of the
        faces (flat), the law derivatives E, G (n_c, 3, 3) and the current areas A (n_c)."""
        data = self.reduced.fill(K_data)
        _add_area_term(self.c_pos, self.c_node, self.c_comp, self.c_src, self.c_w, t, dAf, data)
        orig = np.empty((self.prob.n_c, 3, self.L_max))
        _replace_rows(self.indptr, self.indices, data, self.rix, self.row_len, E, G, A, orig)
        return CondensedJacobian(self, data, E, A, orig)
