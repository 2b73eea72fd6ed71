"""A variable-order Markov model of a symbol sequence, backed off to a base measure.

What a user would fit instead of the papers' first- and second-order tables
(Song, Kotz et al. 2006 found low-order Markov predictors with fallback as good
as LZ, PPM and SPM ones on next-place prediction). Interpolated discounting with
modified Kneser-Ney's three discounts (Chen & Goodman 1998; raw counts at every
order: the continuation counts of KN matter for word types, less for places),
over the last ``k`` symbols, ``h1`` the current one, ``h2`` the one before, ...:

    P_j(w | h) = (max(c(h, w) - D_j(c(h, w)), 0) + gamma(h) P_{j-1}(w | h1..hj-1)) / (c(h) + alpha_j)

with ``h = h1..hj``, ``D_j(c)`` = ``D1``, ``D2`` or ``D3+`` for a count of 1, 2 or
more, ``gamma(h) = D1 N1(h) + D2 N2(h) + D3+ N3+(h) + alpha_j`` (``Nc``: the values
seen ``c`` times after h), and ``P_j = P_{j-1}`` for a history never seen. The
strength ``alpha_j`` makes it the Pitman-Yor form: all ``D = 0`` is the graph
tables' Dirichlet, ``alpha = 0`` modified Kneser-Ney; ``P_0(w | h1)`` is the base (the
geometric kernel of :mod:`.kernel`, as the graph tables back off to). Every
level sums to one over the base's support, so no normalisation is needed.

The order (1 .. ``max_order``) and each order's parameters are chosen on the
training moves only: ``n_inner`` folds of their groups (demos), order by
order, and the shortest order within 1e-4 bits of the lowest held-out NLL
kept. Moves are rows with ``h1 .. h{max_order}`` (null where the trajectory
is too short), ``dst`` and ``group``.

Examples
--------
>>> import polars as pl
>>> moves = pl.DataFrame({"h1": [1, 1, 1, 1], "h2": [0, 2, 0, 2], "dst": [2, 0, 2, 0],
...                       "group": ["a", "b", "c", "d"]})
>>> base = pl.DataFrame({"src": [1, 1], "dst": [0, 2], "base": [0.5, 0.5]})
>>> m = VariableOrderMarkov(max_order=2, n_inner=2).fit(moves, base)
>>> m.order_
2
"""

from __future__ import annotations

import numpy as np
import polars as pl

START = (0.5, 1.0, 1.5, 1.0)  # (D1, D2, D3+, alpha): modified Kneser-Ney, a little Dirichlet
BOUNDS = ((0.0, 1.0), (0.0, 2.0), (0.0, 3.0), (0.0, 1000.0))
_TINY = 1e-300


def history(j: int) -> list[str]:
    """The history columns of order ``j``: ``h1 .. hj``."""
    return [f"h{i}" for i in range(1, j + 1)]


def _counts(train: pl.DataFrame, order: int) -> list[tuple[pl.DataFrame, pl.DataFrame]]:
    """Per order j = 1..order, the count tables of ``train``: ``(h1..hj, dst, c_hw)`` and
    ``(h1..hj, c_h, n1, n2, n3)`` (how many values were seen once, twice, three times or
    more after h). A row stands for ``_n`` moves if ``train`` has that column (the inner
    folds count deduplicated moves), else for one."""
    n = pl.col("_n").sum() if "_n" in train.columns else pl.len()
    out = []
    for j in range(1, order + 1):
        h = history(j)
        hw = train.drop_nulls(h).group_by(*h, "dst").agg(n.alias("c_hw"))
        hh = hw.group_by(h).agg(pl.col("c_hw").sum().alias("c_h"), (pl.col("c_hw") == 1).sum().alias("n1"),
                                (pl.col("c_hw") == 2).sum().alias("n2"),
                                (pl.col("c_hw") >= 3).sum().alias("n3"))
        out.append((hw, hh))
    return out


def _lookup(counts: list[tuple[pl.DataFrame, pl.DataFrame]], query: pl.DataFrame) -> list[np.ndarray]:
    """Per order of ``counts``, (5, n_query) rows c(h, w), c(h), N1, N2, N3+(h) of the query
    rows (zeros where unseen). ``query`` has ``h1..`` and ``dst``."""
    out = []
    q = query.select(*history(len(counts)), "dst").with_row_index("_q")
    for j, (hw, hh) in enumerate(counts, start=1):
        h = history(j)
        r = (q.join(hw, on=[*h, "dst"], how="left").join(hh, on=h, how="left").sort("_q")
             .select(pl.col("c_hw", "c_h", "n1", "n2", "n3").fill_null(0).cast(pl.Float64)))
        out.append(r.to_numpy().T)
    return out


def _stats(train: pl.DataFrame, query: pl.DataFrame, order: int) -> list[np.ndarray]:
    """:func:`_lookup` of the query rows in :func:`_counts` of ``train`` up to ``order``."""
    return _lookup(_counts(train, order), query)


def _interpolate(base: np.ndarray, stats: list[np.ndarray], discounts) -> np.ndarray:
    """P_order at each query row from P_0 = ``base``, the per-order stats and each order's
    ``(D1, D2, D3+, alpha)``: the discounts of values seen once, twice, three times or more,
    and the strength."""
    p = base.astype(np.float64)
    for (c_hw, c_h, n1, n2, n3), (d1, d2, d3, a) in zip(stats, discounts):
        d = np.where(c_hw >= 3, d3, np.where(c_hw >= 2, d2, np.where(c_hw >= 1, d1, 0.0)))
        gamma = d1 * n1 + d2 * n2 + d3 * n3 + a
        p = np.where(c_h > 0, (np.maximum(c_hw - d, 0.0) + gamma * p) / np.maximum(c_h + a, 1e-12), p)
    return p


def _bits(p: np.ndarray) -> np.ndarray:
    """-log2 p, floored at ``_TINY`` (a move the model gives no mass costs ~997 bits, not inf)."""
    return -np.log2(np.maximum(p, _TINY))


def _level_nll(q: np.ndarray, stats: np.ndarray, n: np.ndarray, d) -> tuple[float, np.ndarray]:
    """The bits of one level over P_{j-1} = ``q`` at rows of seen histories (``c(h) > 0``),
    each row ``n`` moves, and their gradient w.r.t. ``d`` = (D1, D2, D3+, alpha): what
    L-BFGS-B needs per step, without finite differences (five evaluations a step) or the
    lower levels recomputed."""
    c_hw, c_h, n1, n2, n3 = stats
    d1, d2, d3, a = (float(x) for x in d)
    cls = np.minimum(c_hw, 3).astype(np.intp)  # 0 unseen, 1, 2, 3+
    kept = c_hw - np.array([0.0, d1, d2, d3])[cls]
    live = kept > 0  # max(c_hw - d, 0): no gradient where clipped
    z = np.maximum(c_h + a, 1e-12)
    p = (np.maximum(kept, 0.0) + (d1 * n1 + d2 * n2 + d3 * n3 + a) * q) / z
    # d bits / d p = -1 / (p ln 2), none below the floor; d p / d D_c = (N_c q - [c(h, w) = c,
    # live]) / z; d p / d alpha = (q - p) / z. Sums, not BLAS dots: those spin threads.
    w = np.where(p > _TINY, -n / (np.maximum(p, _TINY) * np.log(2.0) * z), 0.0)
    wq = w * q
    own = np.bincount(cls[live], weights=w[live], minlength=4)  # d (c_hw - D) / d D = -1
    grad = np.array([(wq * n1).sum() - own[1], (wq * n2).sum() - own[2],
                     (wq * n3).sum() - own[3], (wq - w * p).sum()])
    return float((n * _bits(p)).sum()), grad


class VariableOrderMarkov:
    """Interpolated discounting (modified Kneser-Ney with a strength) over the last symbols.

    Parameters
    ----------
    max_order : int
        The longest history tried (4: the data seldom supports more).
    n_inner : int
        Folds of the training groups the order and discounts are chosen on.
    seed : int
        Deals the groups into the inner folds.

    Attributes
    ----------
    order_ : int
        The chosen order (1 = first order, backed off to the base).
    discounts_ : tuple of (float, float, float, float)
        The chosen ``(D1, D2, D3+, alpha)`` of each order 1..``order_``.
    inner_nll_ : list of float
        The inner folds' NLL (bits per move) at order 0 (the base), 1, ... as chosen.
    """

    def __init__(self, *, max_order: int = 4, n_inner: int = 5, seed: int = 0) -> None:
        self.max_order = max_order
        self.n_inner = n_inner
        self.seed = seed

    def fit(self, moves: pl.DataFrame, base: pl.DataFrame) -> VariableOrderMarkov:
        """Keep ``moves`` (the counts) and ``base`` (``src, dst, base``); choose order and
        discounts by inner folds of ``moves``' groups."""
        if not 1 <= self.max_order <= 8 or self.n_inner < 2:
            raise ValueError("max_order must be in 1..8 and n_inner at least 2")
        self.base_ = base.select(pl.col("src").cast(pl.Int64).alias("h1"), pl.col("dst").cast(pl.Int64),
                                 pl.col("base").cast(pl.Float64))
        cols = [c for c in history(self.max_order) if c in moves.columns]
        self.moves_ = moves.select(*[pl.col(c).cast(pl.Int64) for c in cols],
                                   pl.col("dst").cast(pl.Int64), "group")
        for c in history(self.max_order)[len(cols):]:
            self.moves_ = self.moves_.with_columns(pl.lit(None, pl.Int64).alias(c))
        self.order_, self.discounts_, self.inner_nll_ = self._choose()
        return self

    def _inner_folds(self) -> list[tuple[pl.DataFrame, pl.DataFrame]]:
        """(train, held) of each inner fold of the groups: the distinct ``(h1..h{max_order},
        dst)`` of each fold's moves, ``_n`` moves each (they count and score alike: ~8 times
        fewer rows on real moves)."""
        groups = sorted(self.moves_["group"].unique().to_list())
        if len(groups) < 2:
            return []
        k = min(self.n_inner, len(groups))
        perm = np.random.default_rng([self.seed, 33]).permutation(len(groups))
        fold_of = pl.DataFrame({"group": [groups[i] for i in perm], "_f": np.arange(len(groups)) % k})
        m = (self.moves_.join(fold_of, on="group", how="left", maintain_order="left")
             .group_by("_f", *history(self.max_order), "dst", maintain_order=True).agg(_n=pl.len()))
        return [(m.filter(pl.col("_f") != f), m.filter(pl.col("_f") == f)) for f in range(k)]

    def _choose(self) -> tuple[int, tuple[tuple[float, float, float], ...], list[float]]:
        """Greedy, order by order: the discounts of order j that minimise the inner folds' NLL
        given those below it (L-BFGS-B within D1 <= 1, D2 <= 2, D3+ <= 3, alpha <= 1000, on
        the analytic gradient, P_{j-1} of the orders already chosen kept), up to ``max_order``;
        then the shortest order within 1e-4 bits of the lowest NLL."""
        from scipy.optimize import minimize  # loaded only when fitting

        bases, counts, stats = [], [], []
        for train, held in self._inner_folds():
            held = held.join(self.base_, on=["h1", "dst"], how="inner", maintain_order="left")  # scorable
            if held.height:
                bases.append(held["base"].to_numpy())
                counts.append(held["_n"].to_numpy())
                stats.append(_stats(train, held, self.max_order))
        if not bases:
            return 1, (START,), []
        # the folds' held-out rows side by side: the NLL is one sum over them all
        p = np.concatenate(bases).astype(np.float64)
        w = np.concatenate(counts).astype(np.float64)
        levels = [np.concatenate([s[j] for s in stats], axis=1) for j in range(self.max_order)]
        n = w.sum()
        chosen: tuple = ()
        scores = [float((w * _bits(p)).sum() / n)]
        for s in levels:  # every order: one may add nothing and the next much
            seen = s[1] > 0  # an unseen history keeps P_{j-1}: a constant of the fit
            args = p[seen], s[:, seen], w[seen]
            rest = float((w[~seen] * _bits(p[~seen])).sum())

            def f(d: np.ndarray, args=args, rest=rest) -> tuple[float, np.ndarray]:
                bits, grad = _level_nll(*args, d)
                return (rest + bits) / n, grad / n

            res = minimize(f, np.asarray(START), jac=True, method="L-BFGS-B", bounds=BOUNDS)
            d = tuple(float(x) for x in res.x)
            chosen = (*chosen, d)
            p = _interpolate(p, [s], (d,))
            scores.append(float((w * _bits(p)).sum() / n))
        # the shortest order within 1e-4 bits of the best
        best = min(scores[1:])
        order = next(j for j in range(1, len(scores)) if scores[j] <= best + 1e-4)
        chosen, scores = chosen[:order], scores[:order + 1]
        return len(chosen), chosen, scores

    def counts(self) -> list[tuple[pl.DataFrame, pl.DataFrame]]:
        """The count tables of ``moves_`` up to ``order_`` (:func:`_counts`), built once per
        ``moves_`` (a bot asks every step; a cross-fitted copy gets its own moves)."""
        cache = getattr(self, "_counts_cache", None)
        if cache is None or cache[0] is not self.moves_:
            cache = self._counts_cache = (self.moves_, _counts(self.moves_, self.order_))
        return cache[1]

    def predict_proba(self, queries: pl.DataFrame) -> pl.DataFrame:
        """``(row, dst, base, p)`` over the base's support of each query's ``h1`` (queries with
        ``h1..``; ``row`` is the query's position). A query whose ``h1`` has no support
        gets no rows."""
        q = queries.select(*[pl.col(c).cast(pl.Int64) for c in history(self.order_)]).with_row_index(
            "row")
        cand = q.join(self.base_, on="h1", how="inner").sort("row", "dst")
        p = _interpolate(cand["base"].to_numpy(), _lookup(self.counts(), cand), self.discounts_)
        return cand.select(pl.col("row").cast(pl.Int64), "dst", "base").with_columns(p=pl.Series(p))
