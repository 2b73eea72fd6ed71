"""Behaviour cloning, small: a conditional logit choosing among candidates.

Modern behaviour cloning learns the next action from the state with a
classifier (Pearce & Zhu 2021 on Counter-Strike). The choice here is among a
step's candidates (the next waypoints the kernel considers), so the classifier
is McFadden's conditional logit: each candidate ``c`` of a choice gets the
score ``x_c . beta`` and ``P(c) = softmax`` over the choice's candidates. The
features carry the state (a candidate's features can be a state variable times
how much the candidate leads toward what that state wants). ``beta`` maximises
the L2-penalised log-likelihood (convex; L-BFGS), with the features
standardised on the training rows. Rows are (choice, candidate) pairs, a
choice's rows contiguous.

Examples
--------
>>> import numpy as np
>>> x = np.array([[1.0], [0.0], [1.0], [0.0]])
>>> m = ConditionalLogit(l2=1e-6).fit(x, np.array([0, 0, 1, 1]), np.array([True, False, True, False]))
>>> bool(m.predict_proba(x, np.array([0, 0, 1, 1]))[0] > 0.99)
True
"""

from __future__ import annotations

import numpy as np


def _group_max(scores: np.ndarray, choice: np.ndarray, n: int) -> np.ndarray:
    """Per choice, the largest score: by ``reduceat`` when a choice's rows are contiguous
    (the usual layout, and far faster than ``maximum.at``)."""
    if len(choice) and np.all(choice[1:] >= choice[:-1]):
        return np.maximum.reduceat(scores, np.searchsorted(choice, np.arange(n)))
    top = np.full(n, -np.inf)
    np.maximum.at(top, choice, scores)
    return top


def _softmax_by(scores: np.ndarray, choice: np.ndarray, n: int) -> np.ndarray:
    e = np.exp(scores - _group_max(scores, choice, n)[choice])
    return e / np.bincount(choice, weights=e, minlength=n)[choice]


def _codes(choice: np.ndarray) -> tuple[np.ndarray, int]:
    _, code = np.unique(choice, return_inverse=True)
    code = code.reshape(-1)
    return code, int(code.max(initial=-1)) + 1


class ConditionalLogit:
    """Softmax over each choice's candidates of a linear score.

    Parameters
    ----------
    l2 : float
        Penalty on the standardised coefficients, per choice (the penalty is
        ``l2 * n_choices * |beta|^2 / 2``).
    max_iter : int
        L-BFGS iterations.

    Attributes
    ----------
    coef_ : ndarray of shape (n_features,)
        Coefficients on the raw features.
    intercept_ : float
        0: a constant shifts every candidate of a choice alike.
    n_iter_ : int
    """

    def __init__(self, *, l2: float = 1e-3, max_iter: int = 200) -> None:
        self.l2 = l2
        self.max_iter = max_iter

    def fit(self, x: np.ndarray, choice: np.ndarray, chosen: np.ndarray) -> ConditionalLogit:
        """``x`` (rows, features), ``choice`` id per row, ``chosen`` the row taken (one per
        choice; a choice without one is dropped)."""
        from scipy.optimize import minimize  # loaded only when fitting

        x = np.asarray(x, np.float64)
        code, n = _codes(np.asarray(choice))
        chosen = np.asarray(chosen, bool)
        has = np.bincount(code, weights=chosen, minlength=n) == 1
        keep = has[code]
        x, chosen = x[keep], chosen[keep]
        code, n = _codes(code[keep])
        mu, sd = x.mean(0), x.std(0)
        sd[sd == 0] = 1.0
        z = (x - mu) / sd
        lam = self.l2 * n

        # products by einsum, not BLAS: a BLAS sum's order follows its thread count, so a
        # fit inline and one in a pool worker (one thread) would part in the last bits
        def f(beta: np.ndarray) -> tuple[float, np.ndarray]:
            s = np.einsum("ij,j->i", z, beta)
            top = _group_max(s, code, n)
            e = np.exp(s - top[code])
            total = np.bincount(code, weights=e, minlength=n)
            p = e / total[code]
            ll = s[chosen].sum() - (np.log(total) + top).sum()
            grad = z[chosen].sum(0) - np.einsum("i,ij->j", p, z)
            return -ll + 0.5 * lam * np.einsum("i,i->", beta, beta), -grad + lam * beta

        from threadpoolctl import threadpool_limits

        with threadpool_limits(1):  # L-BFGS-B's own BLAS calls too: the same bits in any process
            res = minimize(f, np.zeros(z.shape[1]), jac=True, method="L-BFGS-B",
                           options={"maxiter": self.max_iter})
        self.coef_ = res.x / sd
        self.intercept_ = 0.0
        self.n_iter_ = int(res.nit)
        return self

    def predict_proba(self, x: np.ndarray, choice: np.ndarray) -> np.ndarray:
        """P(row's candidate | its choice), per row."""
        if not hasattr(self, "coef_"):
            raise RuntimeError("ConditionalLogit is not fitted")
        code, n = _codes(np.asarray(choice))
        return _softmax_by(np.einsum("ij,j->i", np.asarray(x, np.float64), self.coef_), code, n)
