"""The claims ledger (hppo.reports.claims): the verdict rule, measurements, the claim list."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from hppo.config import paper
from hppo.reports.claim_rule import VERDICTS, Claim, verdict
from hppo.reports.claims import ledger
from hppo.reports.paper_tables import CONVERGENCE_ROWS

INF = math.inf


@pytest.mark.parametrize(
    ("op", "value", "low", "high", "expected"),
    [
        ("<", 0.5, 0.2, 0.4, "holds"),
        ("<", 0.5, 0.2, 0.5, "not comparable"),  # touches the bar: straddles it
        ("<", 0.5, 0.5, 0.9, "does not hold"),
        ("<=", 0.5, 0.2, 0.5, "holds"),
        ("<=", 0.5, 0.5, 0.9, "not comparable"),
        ("<=", 200, 20, INF, "not comparable"),  # a seed never converged: no upper bound
        ("<=", 200, INF, INF, "does not hold"),  # none converged
        (">", 0.98, 0.985, 0.99, "holds"),
        (">", 0.98, 0.95, 0.98, "does not hold"),
        (">=", 0.98, 0.98, 0.99, "holds"),
        (">", 0.9, 0.85, 0.95, "not comparable"),
        ("~", 100, 70, 80, "holds"),  # meets [75, 125]
        ("~", 100, 130, 160, "does not hold"),
        ("~", 100, 10, 70, "does not hold"),
        ("~", 1.75, 0.5, 8.0, "holds"),  # a wide CI is consistent with the claim
        ("~", 0.8, math.nan, math.nan, "not comparable"),  # one value: no CI
    ],
)
def test_verdict_rule(op: str, value: float, low: float, high: float, expected: str) -> None:
    v, reason = verdict(op, value, low, high)
    assert v == expected and reason


def test_verdict_tolerance_is_relative_and_per_claim() -> None:
    # 0.98 +- 3 % reaches down to 0.9506, +- 2 % only to 0.9604
    assert verdict("~", 0.98, 0.955, 0.958, tolerance=0.03)[0] == "holds"
    assert verdict("~", 0.98, 0.955, 0.958, tolerance=0.02)[0] == "does not hold"
    with pytest.raises(ValueError, match="op must be one of"):
        verdict("==", 1.0, 0.0, 2.0)


def _episodes() -> pd.DataFrame:
    """Two controllers, 2 seeds x 10 episodes of none; 'b' also under impulse."""
    rng = np.random.default_rng(0)
    rows = []
    for c, err, u in (("a", 0.3, 2.0), ("b", 1.0, 4.0)):
        for seed in (0, 1):
            for e in range(10):
                rows.append({"plant": "p", "controller": c, "scenario": "none", "seed": seed,
                             "episode": e, "success": e < (9 if c == "a" else 2),
                             "err": err + 0.01 * rng.standard_normal(), "u": u,
                             "t_rec": np.nan if (c == "b" and e < 8) else 1.0})  # fmt: skip
    return pd.DataFrame(rows)


def _conv() -> pd.DataFrame:
    return pd.DataFrame({"plant": "p", "controller": ["a", "a", "a", "b", "b", "b"],
                         "seed": [0, 1, 2, 0, 1, 2],
                         "episodes": [100.0, 110.0, 120.0, 300.0, np.nan, 310.0],
                         "paper_episodes": np.nan})  # fmt: skip


def _ledger(*claims: Claim) -> pd.DataFrame:
    return ledger(claims, _episodes(), _conv(), definitions={("p", "err"): "the error"},
                  convergence_rows=CONVERGENCE_ROWS).set_index("claim")  # fmt: skip


#: one claim of each kind on the hand-made cells
KINDS = (
    Claim("bar", "p", "a's error < 0.5", "err", "a", "<", 0.5, "deg"),
    Claim("value", "p", "b's error 0.5", "err", "b", "~", 0.5, "deg"),
    Claim("ratio", "p", "a's effort 50 % of b's", "u", "a", "~", 0.5, "x", versus="b"),
    Claim("rate", "p", "a succeeds in 90 %", "success", "a", "~", 0.9, ""),
    Claim("conv", "p", "a within 150", "convergence_episodes", "a", "<=", 150, "episodes"),
    Claim("conv-ratio", "p", "b 2.6x slower", "convergence_episodes", "b", "~", 2.6, "x",
          versus="a"),
    Claim("never", "p", "b recovers within 2 s", "t_rec", "b", "<=", 2.0, "s",
          statistic="median"),
    Claim("gone", "p", "under a push", "err", "a", "<", 0.5, "deg", scenario="impulse"),
    Claim("differs", "p", "a's error < 0.5", "err", "a", "<", 0.5, "deg",
          differs="the paper's error is another one"),
)  # fmt: skip


def test_ledger_measures_each_kind_of_claim() -> None:
    t = _ledger(*KINDS)
    assert set(t["verdict"]) <= set(VERDICTS)
    assert t.loc["bar", "verdict"] == "holds"
    assert t.loc["bar", "measured"] == pytest.approx(0.3, abs=0.01)
    assert t.loc["bar", "n"] == "20 episodes, 2 seeds" and t.loc["bar", "definition"] == "the error"
    assert t.loc["value", "verdict"] == "does not hold"
    assert t.loc["ratio", "measured"] == pytest.approx(0.5) and t.loc["ratio", "verdict"] == "holds"
    # 18 of 20: Wilson CI, meets 0.9 +- 25 %
    assert t.loc["rate", "measured"] == pytest.approx(0.9) and t.loc["rate", "verdict"] == "holds"
    assert t.loc["rate", "ci_low"] < 0.9 < t.loc["rate", "ci_high"] <= 1.0
    # medians over seeds: a 110, b 310 (its never counts as infinite, above the median)
    assert t.loc["conv", "measured"] == 110 and t.loc["conv", "verdict"] == "holds"
    assert t.loc["conv-ratio", "measured"] == pytest.approx(310 / 110)
    assert t.loc["conv-ratio", "ci_high"] == math.inf and t.loc["conv", "n"] == "3 seeds"
    # 16 of 20 never recovered: the median is infinite, the claim does not hold
    assert t.loc["never", "measured"] == math.inf and t.loc["never", "verdict"] == "does not hold"
    assert t.loc["gone", "verdict"] == "not comparable"
    assert t.loc["gone", "reason"].startswith("not run: p/a/impulse")
    assert t.loc["differs", "verdict"] == "not comparable"
    assert "another one" in t.loc["differs", "reason"] and "holds" in t.loc["differs", "reason"]


def test_a_cell_without_values_is_not_comparable_and_says_why() -> None:
    t = _ledger(Claim("mean", "p", "b recovers within 2 s", "t_rec", "b", "<=", 2.0, "s"))
    # by the mean, the 16 nevers are left out: 4 values, all 1 s, which would hold (the
    # claims on a time to an event take the median, nevers included: see "never" above)
    assert t.loc["mean", "n"] == "4 of 20 episodes, 2 seeds" and t.loc["mean", "verdict"] == "holds"
    e = _episodes()
    e["t_rec"] = np.nan
    out = ledger([Claim("x", "p", "", "t_rec", "a", "<", 1.0, "s")], e, _conv(),
                 definitions={}, convergence_rows=CONVERGENCE_ROWS)  # fmt: skip
    assert out["verdict"][0] == "not comparable" and "0 of 20 episodes" in out["reason"][0]


def test_the_paper_s_claims_are_complete_and_measurable() -> None:
    claims = paper.CLAIMS
    assert len(claims) >= 14 and len({c.id for c in claims}) == len(claims)
    for c in claims:
        rows = {m: scen for m, scen, _, _ in paper.ROWS[c.plant]}
        # measured by a row of its plant's table (so its definition is the row's) ...
        assert c.metric in rows, c.id
        # ... in a cell the compare runs: a table scenario of that row, or a claim-only cell
        assert c.scenario in rows[c.metric] or c.scenario in paper.CLAIM_CELLS or (
            c.metric in CONVERGENCE_ROWS), c.id  # fmt: skip
        assert c.controller in paper.CONTROLLERS and c.versus in (None, *paper.CONTROLLERS)
        assert c.op in ("<", "<=", ">", ">=", "~") and c.statistic in ("mean", "median")
    words = " ".join(c.words for c in claims)
    for number in ("200", "350", "75 %", "495", "480", "20 steps", "0.8 deg", "0.5 deg",
                   "58 %", "1.8 s", "300 episodes", "1200", "800", "50 %", "0.98", "1.7",
                   "2.8", "40 %", "0.95", "10 %"):  # fmt: skip
        assert number in words, number
