"""The best k stored movements, certified: branch and bound over supports, on the Gram matrix.

The tree enumerates each k-subset once, as an ascending run of indices in a
fixed order of the bases (the most correlated with the demonstration first).
A node is a prefix F whose last index is b; every support below it lies in
F and the bases after b (the tail), so it explains no more than F and the
whole tail together (leaps and bounds: projection only grows with its span).
One backward elimination gives, for every b, the Gram matrix and the
correlations with the tail projected out, so a node's bound is one
|F| x |F| solve. A node whose bound cannot beat the best support found is cut.

At depth k - 2 the node T is a leaf: the pair {i, j} from the tail that T
misses the most is found in closed form for every pair at once. With T
projected out (R, r, d = diag R) the pair explains

    r_i^2 / d_i + (r_j - R_ij r_i / d_i)^2 / (d_j - R_ij^2 / d_i)

more. The first incumbent is the swap search's local optimum, which is
usually the answer; the tree proves it or finds better.

Admissibility is the exhaustive search's own (``dictionary._subsets``): a
support counts if it can be built as a (k-2)-subset, in ascending index
order, and then a pair, each basis keeping DEGENERATE of its energy outside
what came before. The leaf keeps a necessary condition for that (det G_SS >
DEGENERATE^(k-2)); the winner of each leaf is checked in full, so the
optimum is the exhaustive search's, support for support.

The leaves are scored by one of two scorers with the same arithmetic: numpy's
(a dozen passes over each leaf's table, both triangles) or a compiled loop
(``dictionary._leaf_kernel``, numba), which walks the leaves below each
(k-3)-prefix itself, tests each pair once against the incumbent without a
division, and returns only the leaves that may beat it: 8 times numpy's speed
at k = 4, 13 times at k = 5, and it reaches k = 6 of 96 (9e8 pairs, under a
second on two threads). Loading it costs a process 0.6 s, so it is loaded only once numpy
has spent that much (``dictionary.compiled``).

The search counts the pairs it scores; past ``max_pairs`` (by default the
scorer's own budget) it stops and returns the best admissible support found,
flagged ``exact=False``.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from itertools import combinations
from math import comb

import numpy as np

from dictionary import compiled
from dictionary._subsets import (
    DEGENERATE,
    SubsetFit,
    _admissible,
    _fit,
    _normalised,
    exact_best,
    greedy_support,
    swap_search,
)

# pairs a search may score before it gives up its certificate: numpy's (k = 5 of 96: 6e7) and the
# compiled scorer's, which tests most pairs without a division (k = 6 of 96: 9.3e8)
MAX_PAIRS = 100_000_000
MAX_PAIRS_COMPILED = 2_000_000_000
MAX_NODES = 2_000_000  # nodes a level may keep (each leaf holds up to C(N, 2) pairs)
NODE_BATCH = 400_000  # node-basis cells expanded at once (a bound batch of 50 MB at k = 6)
# leaf pairs numpy scores per array operation: fewer, larger calls beat cache-sized ones
CHUNK = 1_048_576
# a tail basis this close to the span of the later ones ends the tail bounds (they stay E)
PIVOT = 1e-9
# a node is cut only when its bound is below the incumbent by this share of the energy
MARGIN = 1e-9
# the share of the pairs scored first, below the first parents (the most correlated bases): their
# leaves, settled, raise the incumbent the rest are tested against when the swap search's was poor
FIRST_SHARE = 0.05
PAIRS_A_THREAD = 20_000_000  # a thread more for each (about 20 ms of the compiled scorer's work)


# What numpy spends on a leaf pair, against the compiled scorer's loading (dictionary.compiled).
NUMPY_S_PER_PAIR = 14e-9


def _load_leaf_kernel():
    from dictionary._leaf_kernel import leaves_above

    return leaves_above


def search_numpy_s(n_bases: int, k: int) -> float:
    """What one certified best-k search of ``n_bases`` would spend scoring its leaves in numpy (each
    k-subset is one leaf pair), the estimate ``dictionary.compiled`` weighs against loading the
    compiled scorer.

    Parameters
    ----------
    n_bases : int
        Bases in the database.
    k : int
        Bases to keep.

    Returns
    -------
    float
        Seconds.
    """
    return comb(n_bases, min(k, n_bases)) * NUMPY_S_PER_PAIR


def _leaf_engine(pairs: int):
    """The compiled leaf scorer, or None for numpy's (``dictionary.compiled``'s rule: one k = 4
    selection, 60 ms in numpy, never pays the 0.6 s load; a batch or a loop does after a dozen, and
    k = 5 at once)."""
    return compiled.kernel(_load_leaf_kernel, pairs * NUMPY_S_PER_PAIR)


def _quadratic(g: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """r^T g^-1 r for a stack of small positive definite g (B, m, m), by a Cholesky written out over
    the stack (numpy's batched linalg costs microseconds a matrix); ok is False where a pivot
    fails."""
    m = g.shape[1]
    chol = np.zeros_like(g)
    z = np.zeros_like(r)
    ok = np.ones(len(g), dtype=bool)
    for i in range(m):
        pivot = g[:, i, i] - np.einsum("bk,bk->b", chol[:, i, :i], chol[:, i, :i])
        ok &= pivot > PIVOT
        root = np.sqrt(np.where(ok, pivot, 1.0))
        chol[:, i, i] = root
        for j in range(i + 1, m):
            chol[:, j, i] = (
                g[:, j, i] - np.einsum("bk,bk->b", chol[:, j, :i], chol[:, i, :i])
            ) / root
        z[:, i] = (r[:, i] - np.einsum("bk,bk->b", chol[:, i, :i], z[:, :i])) / root
    return np.einsum("bm,bm->b", z, z), ok


def _pairs(n: int, last: np.ndarray, more: int = 2) -> np.ndarray:
    """Subsets below each node whose last index is ``last``: C(N - 1 - last, more), the bases it
    still adds (2 below a leaf, each subset one pair of its table)."""
    length = np.maximum(n - 1 - np.asarray(last, dtype=np.int64), 0)
    count = np.ones_like(length)
    for step in range(more):
        count = count * np.maximum(length - step, 0) // (step + 1)
    return count


def _blocks(length: int, smallest: int = 16) -> list[tuple[slice, slice]]:
    """Blocks (rows, columns) of a symmetric L x L pair table that hold every pair {i, j} at least
    once: the first half of the rows against every column, then the rest likewise, down to
    ``smallest``."""
    blocks, start = [], 0
    while length - start > smallest:
        half = start + (length - start) // 2
        blocks.append((slice(start, half), slice(start, length)))
        start = half
    blocks.append((slice(start, length), slice(start, length)))
    return blocks


def admissible(gn: np.ndarray, support) -> bool:
    """True if some split of ``support`` into a (k-2)-subset (ascending) and a pair keeps every step
    above DEGENERATE: the exhaustive search's rule, on the normalised Gram matrix ``gn``. Every
    split is checked at once (a settle offers many supports the rule refuses)."""
    s = sorted(int(v) for v in support)
    if len(s) < 2:
        return True
    splits = list(combinations(s, 2))
    pairs = np.array(splits)
    rest = np.array([[v for v in s if v not in pair] for pair in splits]).reshape(len(splits), -1)
    ok = _admissible(gn, rest)
    pairs, rest = pairs[ok], rest[ok]
    r = gn[pairs[:, :, None], pairs[:, None, :]]
    if rest.shape[1]:
        inside = np.linalg.solve(
            gn[rest[:, :, None], rest[:, None, :]], gn[rest[:, :, None], pairs[:, None, :]]
        )
        r = r - gn[pairs[:, :, None], rest[:, None, :]] @ inside
    keeps = (
        (r[:, 0, 0] > DEGENERATE)
        & (r[:, 1, 1] > DEGENERATE)
        & (r[:, 0, 0] * r[:, 1, 1] - r[:, 0, 1] ** 2 > DEGENERATE)
    )
    return bool(keeps.any())


def _explained(gn: np.ndarray, cn: np.ndarray, support) -> float:
    s = np.asarray(list(support), dtype=int)
    return float(cn[s] @ np.linalg.solve(gn[np.ix_(s, s)], cn[s]))


class _Tails:
    """For every b: the Gram matrix and correlations with the bases after b projected out, and the
    energy those bases explain (one backward elimination, N rank-1 updates)."""

    def __init__(self, gp: np.ndarray, cp: np.ndarray, energy: float):
        n = len(cp)
        self.energy = energy
        self.gram = np.empty((n, n, n))
        self.corr = np.zeros((n, n))
        self.explained = np.full(n, energy)
        g, c, explained = gp.copy(), cp.copy(), 0.0
        for b in range(n - 1, -1, -1):
            self.gram[b], self.corr[b], self.explained[b] = g, c, explained
            pivot = g[b, b]
            # the tail spans (numerically) the rest: no bound below E from here on,
            if pivot <= PIVOT:
                # an identity block and no correlation: the bound is E itself
                self.gram[:b] = np.eye(n)
                break
            column = g[:, b] / pivot
            explained += c[b] ** 2 / pivot
            c = c - column * c[b]
            g = g - np.outer(column, g[b])

    def bound(self, prefixes: np.ndarray) -> np.ndarray:
        """Per row F (ascending, last index b): what F and the bases after b explain together."""
        b = prefixes[:, -1]
        g = self.gram[b[:, None, None], prefixes[:, :, None], prefixes[:, None, :]]
        r = self.corr[b[:, None], prefixes]
        gain, ok = _quadratic(g, r)
        gain[~ok] = self.energy  # F (nearly) inside the tail's span: no bound
        out = self.explained[b] + gain
        out[~np.isfinite(out) | (gain < 0)] = self.energy
        return np.minimum(out, self.energy)


class _Search:
    def __init__(
        self, gram: np.ndarray, c: np.ndarray, energy: float, k: int, max_pairs: int, kernel=None
    ):
        self.gn, self.cn, _ = _normalised(gram, c)
        self.n, self.k, self.max_pairs = len(c), k, max_pairs
        self.kernel = kernel  # the compiled leaf scorer, or None for numpy's
        self.order = np.argsort(-(self.cn**2), kind="stable")
        self.gp = self.gn[np.ix_(self.order, self.order)]
        self.cp = self.cn[self.order]
        self.energy = energy
        self.pairs = 0
        self.rescored = 0  # leaves scored again, their winner refused
        self.best_value = -np.inf
        self.best_support: list[int] | None = None

    def offer(self, support, value: float | None = None) -> bool:
        """Take ``support`` (original indices) as the incumbent if it is admissible and explains
        more."""
        if not admissible(self.gn, support):
            return False
        value = _explained(self.gn, self.cn, support) if value is None else value
        if value > self.best_value:
            self.best_value, self.best_support = value, sorted(int(i) for i in support)
        return True

    def prefixes(self, depth: int | None = None) -> np.ndarray | None:
        """The prefixes of ``depth`` bases (default k - 2, the leaves) whose bounds survive; None
        when the subsets below them would exceed the budget."""
        n, k = self.n, self.k
        depth = k - 2 if depth is None else depth
        tails = _Tails(self.gp, self.cp, self.energy)
        cut = self.best_value - MARGIN * self.energy
        nodes = np.zeros((1, 0), dtype=int)
        j = np.arange(n)
        for m in range(1, depth + 1):
            last = nodes[:, -1] if m > 1 else np.full(1, -1)
            grown = []
            for start in range(0, len(nodes), NODE_BATCH // n):
                rows, cols = np.nonzero(
                    (j[None, :] > last[start : start + NODE_BATCH // n, None])
                    & (j[None, :] <= n - 1 - (k - m))
                )
                children = np.concatenate([nodes[start + rows], cols[:, None]], axis=1)
                grown.append(children[tails.bound(children) > cut])
            nodes = np.concatenate(grown) if grown else np.zeros((0, m), dtype=int)
            # a tree this wide would not be searched within the budget anyway
            if len(nodes) > MAX_NODES:
                return None
        # The leaves are scored in full: stop before the budget is spent on them.
        return None if self._below(nodes).sum() > self.max_pairs else nodes

    def _below(self, nodes: np.ndarray) -> np.ndarray:
        """The k-subsets below each node (each is one pair of one leaf's table)."""
        last = nodes[:, -1] if nodes.shape[1] else np.full(len(nodes), -1)
        return _pairs(self.n, last, self.k - nodes.shape[1])

    def run(self) -> bool:
        """Score every surviving leaf, then settle their winners best first; True when the search
        finished within the budget."""
        if self.kernel is not None:  # it walks the leaves below each parent itself
            parents = self.prefixes(self.k - 3)
            if parents is None:
                return False
            below = self._below(parents)
            self.pairs += int(below.sum())
            first = int(np.searchsorted(np.cumsum(below), FIRST_SHARE * below.sum())) + 1
            for part, pairs in ((parents[:first], below[:first]), (parents[first:], below[first:])):
                if len(part):
                    self._settle_all(*self._score_compiled(part, int(pairs.sum())))
            return True
        nodes = self.prefixes()
        if nodes is None:
            return False
        nodes = nodes[self.n - 1 - nodes[:, -1] >= 2]  # a leaf needs a pair after its last basis
        self.pairs += int(self._below(nodes).sum())
        self._settle_all(nodes, *self._score_numpy_leaves(nodes))
        return True

    def _settle_all(self, nodes: np.ndarray, values: np.ndarray, where: np.ndarray) -> None:
        """Settle the leaves that beat the incumbent, best first (ties: the first in the tree's
        order, as one pass over every leaf would)."""
        for row in np.argsort(-values, kind="stable"):
            if not values[row] > self.best_value:
                break
            t = nodes[row]
            self._settle(t, int(t[-1]), float(values[row]), int(where[row]))

    def _settle(self, t: np.ndarray, b: int, value: float, flat: int) -> None:
        """A leaf's winner beats the incumbent: take it if admissible, else the leaf's next best."""
        length = self.n - b - 1
        gains = None
        while value > self.best_value:
            i, j = divmod(flat, length)
            if i != j and self.offer(self.order[[*t, b + 1 + i, b + 1 + j]], value):
                return
            if gains is None:  # rare: score this leaf again with every pair's full mask
                gains = self._strict(t, b)
                self.rescored += 1
            gains[flat] = gains[i * length + j] = gains[j * length + i] = -np.inf
            flat = int(np.argmax(gains))
            value = float(gains[flat])

    def _strict(self, t: np.ndarray, b: int) -> np.ndarray:
        """One leaf's whole pair table, flat, with -inf wherever the necessary condition fails."""
        projected = self._projected(t[None], b)
        return (self._gains(projected, t[None], b, strict=True)[0] + projected[0][0]).ravel()

    def _score_numpy_leaves(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per leaf: the best value and its flat (i * L + j) place in the tail's pair table."""
        values, where = np.empty(len(nodes)), np.empty(len(nodes), dtype=np.int64)
        with compiled.numpy_time():
            for b in np.unique(nodes[:, -1]):
                rows = np.flatnonzero(nodes[:, -1] == b)
                step = max(1, CHUNK // (self.n - b - 1) ** 2)
                for at in range(0, len(rows), step):
                    part = rows[at : at + step]
                    values[part], where[part] = self._score_numpy(nodes[part], int(b))
        return values, where

    def _score_compiled(
        self, parents: np.ndarray, pairs: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The leaves below ``parents`` (``pairs`` subsets) that may beat the incumbent: (leaves,
        values, where), in the tree's order. Long work is split over threads (the kernel releases
        the GIL), each taking every T-th parent: the first parents hold the longest tails."""
        parents = np.ascontiguousarray(parents, dtype=np.int64)
        parts = min(compiled.threads(), max(1, pairs // PAIRS_A_THREAD))
        if parts == 1:
            return self._walk(parents)
        with ThreadPoolExecutor(parts) as pool:
            # contiguous: a strided view is another type to numba, compiled anew
            shares = [np.ascontiguousarray(parents[p::parts]) for p in range(parts)]
            found = list(pool.map(self._walk, shares))
        leaves, values, where = (np.concatenate(column) for column in zip(*found, strict=True))
        order = np.lexsort(leaves.T[::-1])  # the order one thread would have found them in
        return leaves[order], values[order], where[order]

    def _walk(self, parents: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        slack = MARGIN * self.energy
        floor = DEGENERATE ** (self.k - 2)
        return self.kernel(self.gp, self.cp, parents, self.best_value - slack, slack, floor)

    def _score_numpy(self, part: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Per leaf: the best value and its flat (i * L + j) place in the tail's pair table.

        The table is symmetric in i and j, so not all of it is scored: the top half of the rows
        against every column, then the rest again by halves (every pair {i, j} falls in one block,
        at about 70 % of the whole table's work, in few large array operations)."""
        projected = self._projected(part, b)
        length = self.n - b - 1
        best = np.full(len(part), -np.inf)
        where = np.zeros(len(part), dtype=np.int64)
        for rows, cols in _blocks(length):
            gains = self._gains(projected, part, b, strict=False, rows=rows, cols=cols)
            flat = gains.reshape(len(part), -1)
            at = np.argmax(flat, axis=1)
            value = flat[np.arange(len(part)), at]
            # ties keep the earlier block: the lower row, as the whole table would
            better = value > best
            width = cols.stop - cols.start
            best[better] = value[better]
            where[better] = (
                (rows.start + at[better] // width) * length + cols.start + at[better] % width
            )
        return best + projected[0], where

    def _gains(
        self,
        projected,
        part: np.ndarray,
        b: int,
        strict: bool,
        rows: slice | None = None,
        cols: slice | None = None,
    ) -> np.ndarray:
        """What each pair (i, j) of T's tail adds to T and i, plus what i adds: (B, rows, cols).

        ``rows`` and ``cols`` (positions in the tail; default all) say which block of the table.
        A pair outside the necessary condition scores less than it explains (or -inf with
        ``strict``); ``_settle`` checks every winner, so such a pair never wins unseen.
        """
        _, r, d, w, det_t = projected
        length = self.n - b - 1
        rows, cols = rows or slice(0, length), cols or slice(0, length)
        at_rows, at_cols = (
            slice(b + 1 + rows.start, b + 1 + rows.stop),
            slice(b + 1 + cols.start, b + 1 + cols.stop),
        )
        # R: the block of the Gram matrix with T's directions projected out, in one batched product
        # of (rows, |T|) by (|T|, cols) (no N^3 table of first projections to build for each
        # selection).
        big_r = np.matmul(
            np.stack([wq[:, at_rows] for wq in w], axis=2),
            np.stack([wq[:, at_cols] for wq in w], axis=1),
        )
        np.subtract(self.gp[at_rows, at_cols], big_r, out=big_r)
        floor = DEGENERATE ** (self.k - 2)  # det G_SS = det_T d_i (d_j - R_ij^2 / d_i) must pass it
        # A basis (nearly) inside T's span cannot be in an admissible pair: its row scores as if
        # absent.
        dead = d * det_t[:, None] <= floor
        d_safe = np.maximum(d, floor)
        inv_d = np.where(dead, 0.0, 1.0 / d_safe)
        r_i, inv_i, d_j = r[:, rows], inv_d[:, rows], d[:, cols]
        with np.errstate(all="ignore"):
            x = big_r * (r_i * inv_i)[:, :, None]  # R_ij r_i / d_i
            np.subtract(r[:, None, cols], x, out=x)
            x *= x
            big_r *= big_r
            big_r *= inv_i[:, :, None]
            # d_j - R_ij^2 / d_i: what j keeps beside T and i
            np.subtract(d_j[:, None, :], big_r, out=big_r)
            threshold = (floor / (det_t[:, None] * d_safe[:, rows]))[:, :, None]
            bad = (big_r <= threshold) | dead[:, rows, None] if strict else None
            # Clamped, not masked (a mask costs more than the rest): a pair below the threshold
            # scores less than it explains, and any winner is checked in full.
            np.maximum(big_r, threshold, out=big_r)
            x /= big_r
            x += (r_i * r_i * inv_i)[:, :, None]  # what i adds to T (nothing, for a dead row)
            if bad is not None:
                x[bad] = -np.inf
        return x

    def _projected(self, part: np.ndarray, b: int):
        """Per leaf T: (explained by T, r and d over the tail, T's directions w, det G_TT).

        Gram-Schmidt over T's bases, vectorised over the leaves: w[q] is every basis's coordinate on
        T's q-th orthonormal direction, so the Cholesky factor of G_TT is w read at T's own columns.
        """
        gp, cp = self.gp, self.cp
        tail = slice(b + 1, self.n)
        rows = np.arange(len(part))
        w = [gp[part[:, 0]]]  # (B, N): unit diagonal, so the first direction is the basis itself
        z = [cp[part[:, 0]]]
        det_t = np.ones(len(part))
        for q in range(1, part.shape[1]):
            u = gp[part[:, q]].copy()
            zq = cp[part[:, q]].copy()
            for p, wp in enumerate(w):
                at = wp[rows, part[:, q]]
                u -= at[:, None] * wp
                zq -= at * z[p]
            pivot = np.maximum(u[rows, part[:, q]], np.finfo(float).tiny)
            det_t *= pivot
            w.append(u / np.sqrt(pivot)[:, None])
            z.append(zq / np.sqrt(pivot))
        r = cp[tail][None] - sum(zq[:, None] * wq[:, tail] for zq, wq in zip(z, w, strict=True))
        d = 1.0 - sum(wq[:, tail] ** 2 for wq in w)
        return sum(zq**2 for zq in z), r, d, w, det_t


def _budget(subsets: int, max_pairs: int | None):
    """(the compiled leaf scorer or None, the pairs the tree may score), or (None, None) when the
    tree would not finish within them: each subset is one pair of one leaf, and the cuts rarely
    halve them. Without ``max_pairs`` the budget is the scorer's (MAX_PAIRS or
    MAX_PAIRS_COMPILED); numba is not loaded for a tree past either."""
    limit = MAX_PAIRS_COMPILED if max_pairs is None else max_pairs
    if subsets > 2 * limit:
        return None, None
    kernel = _leaf_engine(subsets)
    if kernel is None and max_pairs is None:
        limit = MAX_PAIRS
    return (kernel, limit) if subsets <= 2 * limit else (None, None)


def certified_best(
    gram: np.ndarray,
    c: np.ndarray,
    energy: float,
    k: int,
    *,
    starts: list | None = None,
    max_pairs: int | None = None,
) -> SubsetFit:
    """The admissible k-subset with the least refit error, by branch and bound.

    Parameters
    ----------
    gram : ndarray of shape (N, N)
        D^T D.
    c : ndarray of shape (N,)
        D^T y.
    energy : float
        y^T y.
    k : int
        Bases to keep.
    starts : list of k-subsets, optional
        Supports to start the local search from (e.g. the lasso's top k); OMP's is always added.
    max_pairs : int, optional
        Pairs the tree may score before it stops; the result is then the best found,
        ``exact=False``. Default: MAX_PAIRS_COMPILED with the compiled leaf scorer (k = 6 of 96
        fits), MAX_PAIRS with numpy's.

    Returns
    -------
    SubsetFit
        ``exact=True`` when the tree was searched to the end; ``candidates`` counts the pairs
        scored.
    """
    n = len(c)
    k = min(k, n)
    if k <= 2:  # every pair in one table: nothing to branch on
        return exact_best(gram, c, energy, k)
    seeds = [greedy_support(gram, c, k)] + [list(s)[:k] for s in (starts or []) if len(s) >= k]
    local = swap_search(gram, c, energy, seeds)
    kernel, budget = _budget(comb(n, k), max_pairs)
    if budget is None:
        return local
    search = _Search(gram, c, energy, k, budget, kernel)
    for support in (local.support, *seeds):
        search.offer(support)
    finished = search.run()
    if search.best_support is None:  # nothing admissible anywhere: the local optimum, unproven
        return local
    return _fit(gram, c, energy, search.best_support, finished, search.pairs)


def best_subset(
    gram: np.ndarray,
    c: np.ndarray,
    energy: float,
    k: int,
    *,
    starts: list | None = None,
    exact_limit: int | None = None,
) -> SubsetFit:
    """The best k bases: proven by branch and bound within ``exact_limit`` pairs, else a swap search
    (``exact=False``). See ``certified_best``.

    Parameters
    ----------
    gram, c, energy, k, starts
        As ``certified_best``.
    exact_limit : int, optional
        Pairs the tree may score (default: the leaf scorer's budget, as ``certified_best``).

    Returns
    -------
    SubsetFit
    """
    return certified_best(gram, c, energy, k, starts=starts, max_pairs=exact_limit)
