"""A claim of the paper and the rule that decides it from a 95 % CI.

A :class:`Claim` names a measured quantity — one row of a compare table
(``metric``) for one controller in one cell (``scenario``), or the ratio of
two controllers' — and what the paper says of it: a bar (``<``, ``<=``,
``>``, ``>=``) or a value (``~``, within a relative ``tolerance``).  The
claims themselves are data (:data:`hppo.config.paper.CLAIMS`);
:func:`hppo.reports.claims.ledger` measures each from compare's per-episode and
convergence tables and :func:`verdict` decides it, by this rule:

- bar ``< b`` (``<=``): **holds** if the 95 % CI's upper bound is below
  (at most) ``b``, **does not hold** if its lower bound is at or above
  (above) ``b``; mirrored for ``>`` and ``>=``;
- value ``~ v``: **holds** if the 95 % CI meets ``[v (1 - tol), v (1 + tol)]``,
  **does not hold** if it misses it;
- **not comparable**, with the reason, when the cell did not run, there is no
  CI (fewer than 2 values), the CI straddles a bar (inconclusive at this size),
  or our definition differs from the paper's in a way that decides it
  (``differs``).

Pure Python: :mod:`hppo.config.paper` holds the claims as :class:`Claim` and is
imported by every command, so nothing here imports numpy or pandas.
"""

from __future__ import annotations

import math
from typing import NamedTuple

#: relative tolerance of a value claim ("~") unless the claim states its own
TOLERANCE = 0.25
OPS = ("<", "<=", ">", ">=", "~")
VERDICTS = ("holds", "does not hold", "not comparable")


class Claim(NamedTuple):
    """One quantitative claim of the paper, and what of ours it is measured by."""

    id: str
    plant: str
    words: str  #: the paper's words (and numbers)
    metric: str  #: a row of the plant's table: a column of episodes.csv or a convergence row
    controller: str
    op: str  #: one of :data:`OPS`
    value: float
    unit: str
    scenario: str = "none"
    versus: str | None = None  #: a ratio claim: metric(controller) / metric(versus)
    tolerance: float = TOLERANCE  #: relative, of a value claim
    differs: str = ""  #: why our definition cannot decide the claim (-> not comparable)
    note: str = ""  #: how the paper's number was read (e.g. its steps converted to s)
    #: ``mean`` over the episodes with a value, or ``median`` for the time to an event, an
    #: episode where it never happened (NaN) counting as infinite
    statistic: str = "mean"


def claimed_text(c: Claim) -> str:
    """The claim as a bar or a value: ``"<= 200 episodes"``, ``"~ 1.75 x (+-25 %)"``."""
    unit = f" {c.unit}" if c.unit else ""
    text = f"{c.op} {c.value:g}{unit}"
    if c.op == "~":
        text += f" (+-{100 * c.tolerance:g} %)"
    return text + (f"; {c.note}" if c.note else "")


def verdict(op: str, value: float, low: float, high: float,
            tolerance: float = TOLERANCE) -> tuple[str, str]:  # fmt: skip
    """``(verdict, reason)`` of a claim ``op value`` given the 95 % CI ``[low, high]``.

    The rule of the module docstring; ``reason`` says why in one phrase.

    Examples
    --------
    >>> verdict("<", 0.5, 0.2, 0.4)
    ('holds', 'the 95 % CI lies below 0.5')
    >>> verdict("~", 100.0, 130.0, 160.0)[0]
    'does not hold'
    >>> verdict(">", 0.9, 0.85, 0.95)[0]
    'not comparable'
    """
    if op not in OPS:
        raise ValueError(f"a claim's op must be one of {', '.join(OPS)}, got {op!r}")
    if math.isnan(low) or math.isnan(high):
        return "not comparable", "no 95 % CI (fewer than 2 values)"
    ci = f"[{low:.3g}, {high:.3g}]"
    if op == "~":
        lo, hi = value * (1 - tolerance), value * (1 + tolerance)
        band = f"{value:g} +-{100 * tolerance:g} % ([{lo:.4g}, {hi:.4g}])"
        if low <= hi and high >= lo:
            return "holds", f"the 95 % CI {ci} meets {band}"
        return "does not hold", f"the 95 % CI {ci} misses {band}"
    below = op in ("<", "<=")
    strict = op in ("<", ">")
    side = "below" if below else "above"
    inside = (high < value if strict else high <= value) if below else (
        low > value if strict else low >= value)  # fmt: skip
    outside = (low >= value if strict else low > value) if below else (
        high <= value if strict else high < value)  # fmt: skip
    if inside:
        return "holds", f"the 95 % CI lies {side} {value:g}"
    if outside:
        return "does not hold", f"the 95 % CI {ci} lies {'above' if below else 'below'} {value:g}"
    return "not comparable", f"inconclusive at this size: the 95 % CI {ci} straddles {value:g}"


def rule_text() -> str:
    """The verdict rule, one paragraph, for the report."""
    return ("Verdict rule: a bar claim (< b, <= b, > b, >= b) **holds** if the 95 % CI lies "
            "on the claim's side of b, **does not hold** if it lies on the other side, and is "
            "**not comparable** (inconclusive) if it straddles b; a value claim (~ v) holds "
            "if the 95 % CI meets v within the row's relative tolerance (default "
            f"{100 * TOLERANCE:g} %) and does not hold otherwise; **not comparable** also when "
            "the cell did not run at this size, has fewer than 2 values, or our definition "
            "differs from the paper's in a way that decides the claim (the reason says "
            "which). Success rates: Wilson CI; continuous metrics: bootstrap CI of the mean "
            "over the episodes (all seeds) that have a value; times to an event: bootstrap CI "
            "of the median over episodes, one where it never happened counting as infinite; "
            "episodes to converge: the same over seeds; ratios: bootstrap CI of the ratio, "
            "each controller resampled on its own.")  # fmt: skip
