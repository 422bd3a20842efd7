"""The claims ledger of ``hppo compare``: ``claims.csv`` and its section of ``report.md``.

The claims are :data:`hppo.config.paper.CLAIMS`; :mod:`hppo.reports.claims` measures
them and gives each its verdict.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from hppo.config import paper
from hppo.reports.claim_rule import rule_text
from hppo.reports.claims import ledger, ledger_markdown
from hppo.reports.paper_tables import CONVERGENCE_ROWS
from hppo.reports.tables import write_csv


def claims_section(run_dir: Path, plants: list[str], episodes: pd.DataFrame,
                    conv: pd.DataFrame, ran: dict[str, dict[str, Any]],
                    defined: dict[tuple[str, str], str],
                    labels: dict[str, str]) -> str:  # fmt: skip
    """Write ``claims.csv`` (:data:`~hppo.config.paper.CLAIMS` measured); its report section.

    ``defined[(plant, metric)]``: the definition of each table row that ran; ``ran[plant]
    ["claim_cells"]``: the task of each claim-only cell, by ``scenario/controller``.
    """
    table = ledger(paper.CLAIMS, episodes, conv, definitions=defined,
                   convergence_rows=CONVERGENCE_ROWS, labels=labels)  # fmt: skip
    write_csv(table, run_dir / "claims.csv")
    counts = table["verdict"].value_counts()
    tally = ", ".join(f"{counts.get(v, 0)} {v}" for v in ("holds", "does not hold",
                                                         "not comparable"))  # fmt: skip
    cells = [f"- {key.split('/')[0]} ({plant}, {labels.get(key.split('/')[1], key)}): "
             f"{paper.CLAIM_CELLS[key.split('/')[0]][2]}; task {spec.name}, start spread "
             f"±{spec.start_spread:g} around its start, {spec.episode_time:g} s, no disturbance"
             for plant in plants
             for key, spec in sorted(ran[plant]["claim_cells"].items())]  # fmt: skip
    return "\n".join([
        "## Claims ledger\n",
        f"Every quantitative claim of the paper ({len(table)}; also `claims.csv`), measured "
        f"at this run's size: {tally}. Definitions: the metric's row of its table above.\n",
        rule_text() + "\n",
        *(["Cells run for the claims only:\n", *cells, ""] if cells else []),
        ledger_markdown(table),
    ])  # fmt: skip
