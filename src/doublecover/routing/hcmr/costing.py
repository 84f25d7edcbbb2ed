"""Fast cost-only realisation of many tours: the ranking of HCMR's candidates."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from doublecover.routing import PlanningProblem
from doublecover.routing.hcmr.basis import EdgeTable, Triple
from doublecover.routing.realise import has_work, item_variants

__all__ = ["TourCoster"]

#: Realisation variants per work item, at most: up to eight sweeps of a cell
#: (:func:`doublecover.decomposition.sweeps`), two directions of a crack.
N_VAR = 8


class TourCoster:
    """Realised lengths of many tours at once, equal to :func:`allocate` with N = 1.

    The tour realisation (:func:`doublecover.routing.realise.realise_tour`)
    chooses per work item the variant minimising the closed sum of joint
    lengths by a cyclic Viterbi; the single-robot split then drops the
    longest joint.  This class runs the same Viterbi, with the same tie
    breaking, vectorised over a batch of tours, on the same variants.  It
    prices joints as straight lines, so it is exact for a convex workspace
    (``tests/test_hcmr.py`` checks the equality).

    Joint lengths are computed on the fly for the consecutive item pairs of
    the tours only: memory is O(batch x tour length x 64), never a table
    over all pairs of G_sim's edges.

    Parameters
    ----------
    problem : PlanningProblem
    batch : int
        Tours evaluated together (bounds the working memory).

    Attributes
    ----------
    starts, ends : (E, 8, 2) float arrays [m]
        First and last point of each variant of each edge (NaN: no such variant).
    hop_sum, hop_max : (E, 8) float arrays [m]
        Total and longest hop inside each variant.
    work : float
        Length of the work (lanes and cracks) of all items [m], alike in every variant.
    """

    def __init__(self, problem: PlanningProblem, *, batch: int = 64) -> None:
        sim = problem.graphs.sim
        self.table = EdgeTable.of(sim)
        self.batch = int(batch)
        t = self.table
        n_e = len(t)
        self.is_item = np.array([has_work(sim[u][v][k], problem.decomposition)
                                 for u, v, k in t.triples], dtype=bool)
        self.starts = np.full((n_e, N_VAR, 2), np.nan)
        self.ends = np.full((n_e, N_VAR, 2), np.nan)
        self.hop_sum = np.zeros((n_e, N_VAR))
        self.hop_max = np.zeros((n_e, N_VAR))
        work = 0.0
        for i in np.flatnonzero(self.is_item):
            u, v, k = t.triples[i]
            var = item_variants(sim[u][v][k], decomposition=problem.decomposition,
                                crack_graph=problem.crack_graph, cache=problem.cache)
            work += sum(w.length for w in var[0].works)
            for j, vr in enumerate(var):
                self.starts[i, j] = vr.start
                self.ends[i, j] = vr.end
                hl = [h.length for h in vr.hops]
                self.hop_sum[i, j] = sum(hl)
                self.hop_max[i, j] = max(hl, default=0.0)
        self.work = work
        self.has_var = ~np.isnan(self.starts[:, :, 0])
        self.n_var = N_VAR

    def joint(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(..., 8, 8) joint lengths from the end of each variant of a to the start of b's."""
        d = np.linalg.norm(self.ends[a][..., :, None, :] - self.starts[b][..., None, :, :],
                           axis=-1)
        return np.where(np.isnan(d), np.inf, d)

    def items(self, tours: Sequence[Sequence[Triple]]) -> tuple[np.ndarray, np.ndarray]:
        """Item edge indices (T, m) and transit-after flags (T, m) of tours."""
        idx = self.table.index
        rows, flags = [], []
        for tour in tours:
            it: list[int] = []
            tr: list[bool] = []
            pending_front = False
            for tri in tour:
                i = idx[tri]
                if self.is_item[i]:
                    it.append(i)
                    tr.append(False)
                elif it:
                    tr[-1] = True
                else:
                    pending_front = True
            if pending_front:
                tr[-1] = True
            rows.append(it)
            flags.append(tr)
        return np.array(rows, dtype=int), np.array(flags, dtype=bool)

    def evaluate(self, tours: Sequence[Sequence[Triple]]) -> dict[str, np.ndarray]:
        """``closed`` chain length, ``single`` robot length, ``connection`` length [m]."""
        out: dict[str, list[np.ndarray]] = {"closed": [], "single": [], "connection": []}
        for lo in range(0, len(tours), self.batch):
            items, transit = self.items(tours[lo: lo + self.batch])
            for key, val in self.evaluate_items(items, transit).items():
                out[key].append(val)
        return {key: np.concatenate(v) if v else np.zeros(0) for key, v in out.items()}

    def _viterbi(self, items: np.ndarray) -> np.ndarray:
        """(T, m) variant choice of the cyclic Viterbi (ties as ``realise._best_variants``)."""
        T, m = items.shape
        V = self.n_var
        ar = np.arange(V)
        cost = np.full((T, V, V), np.inf)  # [t, s0, v]
        first_ok = self.has_var[items[:, 0]]  # padded variants: inf
        cost[:, ar, ar] = np.where(first_ok, self.hop_sum[items[:, 0]], np.inf)
        backs = np.empty((m, T, V, V), dtype=np.int8)
        for k in range(1, m):
            # What the realiser minimises: joints plus the entered item's inner hops.
            d = self.joint(items[:, k - 1], items[:, k]) + self.hop_sum[items[:, k]][:, None, :]
            tot = cost[:, :, :, None] + d[:, None, :, :]  # (T, S, Va, Vb)
            b = np.argmin(tot, axis=2)  # (T, S, Vb)
            backs[k] = b
            cost = np.take_along_axis(tot, b[:, :, None, :], axis=2)[:, :, 0, :]
        dclose = self.joint(items[:, m - 1], items[:, 0])  # (T, Vlast, Vfirst)
        close = cost + np.transpose(dclose, (0, 2, 1))  # [t, s0, v] + d(v -> s0)
        last = np.argmin(close, axis=2)  # (T, S)
        val = np.take_along_axis(close, last[:, :, None], axis=2)[:, :, 0]
        best = np.full(T, np.inf)
        s_best = np.zeros(T, dtype=int)
        for s0 in range(V):  # sequential, strict improvement: same ties as _best_variants
            better = val[:, s0] < best - 1e-12
            best = np.where(better, val[:, s0], best)
            s_best = np.where(better, s0, s_best)
        rows = np.arange(T)
        choice = np.empty((T, m), dtype=int)
        choice[:, m - 1] = last[rows, s_best]
        for k in range(m - 1, 0, -1):
            choice[:, k - 1] = backs[k][rows, s_best, choice[:, k]]
        return choice

    def evaluate_items(self, items: np.ndarray, transit: np.ndarray | None = None
                       ) -> dict[str, np.ndarray]:
        """As :meth:`evaluate`, from item arrays (T, m)."""
        choice = self._viterbi(items)
        m = items.shape[1]
        nxt = np.roll(np.arange(m), -1)
        a_end = self.ends[items, choice]  # (T, m, 2)
        b_start = self.starts[items[:, nxt], choice[:, nxt]]
        joints = np.linalg.norm(a_end - b_start, axis=-1)  # (T, m)
        joints = np.where(np.isnan(joints), np.inf, joints)
        hs = self.hop_sum[items, choice]
        hm = self.hop_max[items, choice]
        closed = self.work + hs.sum(axis=1) + joints.sum(axis=1)
        single = closed - np.maximum(joints.max(axis=1), hm.max(axis=1))
        if transit is None:
            transit = np.zeros_like(items, dtype=bool)
        connection = np.where(transit, 0.0, joints).sum(axis=1)
        return {"closed": closed, "single": single, "connection": connection}
