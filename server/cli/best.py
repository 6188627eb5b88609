"""``pm1r reproduce --best``: both controllers at their best, beside the paper's tuning, and the claims again.

Per case, ADRC and MFC are each tuned (``sim_core.tune``, over ``default_ranges``) for the lowest IAE within the
effort the paper's tuning spent there: the total variation of the voltage below the larger of the two lanes'
under the paper's gains, and the fraction of saturated samples no higher than the larger of theirs (at least
0.01). The tuned lanes then run side by side, as the paper's do, and its claims are checked on them; the claim
that more observer states help ADRC compares it with ADRC with n_ext = 3 tuned on its own under the same limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import sim_core
from sim_core import paper
from sim_core.tune import Constraint, TuneResult, default_ranges, tune

from .tables import num, table

BEST_BUDGET = 500  # candidate runs per lane and case
LANES = ("adrc", "mfc")


@dataclass(frozen=True)
class AtBest:
    """One case with both lanes tuned under the same limits: the limits, each tune, the tuned run."""

    case: str
    constraints: tuple[Constraint, ...]
    tuned: dict[str, TuneResult]
    result: sim_core.Result


def limits_of(result: sim_core.Result) -> tuple[Constraint, ...]:
    """The effort the paper's tuning spent in ``result``: tv_u and sat_frac, the larger of its two lanes'."""
    lanes = [result.lanes[name].metrics for name in LANES]
    tv = max(m["tv_u"] for m in lanes)
    sat = max(0.01, *(m["sat_frac"] for m in lanes))
    return Constraint("tv_u", "<", tv), Constraint("sat_frac", "<", sat)


def at_their_best(results: dict[str, sim_core.Result], budget: int = BEST_BUDGET,
                  seed: int = 0) -> tuple[dict[str, AtBest], list[paper.Verdict]]:
    """Every case of ``results`` with both lanes tuned, and the paper's claims checked on the tuned runs."""
    best: dict[str, AtBest] = {}
    extended: dict[str, sim_core.Result] = {}
    for name, result in results.items():
        sc = result.scenario
        cons = limits_of(result)
        tuned = {lane: tune(sc, lane, default_ranges(sc, lane), "iae", cons, budget, seed) for lane in LANES}
        both = sim_core.with_overrides(sc, {k: v for t in tuned.values() for k, v in t.best.items()})
        best[name] = AtBest(name, cons, tuned, sim_core.simulate(both))
        if paper.needs_extended(name):  # the 5-state ESO tuned on its own, under the same limits
            ext = sim_core.with_overrides(sc, paper.EXTENDED_OVERRIDES)
            t = tune(ext, "adrc", default_ranges(ext, "adrc"), "iae", cons, budget, seed)
            extended[name] = sim_core.simulate(sim_core.with_overrides(both, {**paper.EXTENDED_OVERRIDES, **t.best}))
    return best, paper.evaluate_all({n: b.result for n, b in best.items()}, extended)


def _gains(t: TuneResult) -> str:
    """The best gains, an end of its range marked ``*``."""
    return ", ".join(f"{k.rpartition('.')[2]}={v:.4g}" + ("*" if k in t.at_bound else "") for k, v in t.best.items())


def best_rows(results: dict[str, sim_core.Result], best: dict[str, AtBest]) -> list[list[str]]:
    rows = []
    for name, b in best.items():
        for lane in LANES:
            paper_m, t = results[name].lanes[lane].metrics, b.tuned[lane]
            m = b.result.lanes[lane].metrics
            rows.append([name if lane == LANES[0] else "", lane, f"{paper_m['iae']:.4g}", f"{m['iae']:.4g}",
                         f"{paper_m['tv_u']:.4g}", f"{m['tv_u']:.4g}", "yes" if t.feasible else "NO", _gains(t)])
    return rows


AT_BOUND = ("an end of its range: the optimum may lie beyond. For the claim on more observer states, ADRC with "
            "n_ext = 3 is tuned on its own under the same limits.")
HEADER = ["case", "lane", "IAE paper's gains", "IAE at best", "tv_u paper's gains", "tv_u at best", "within",
          "best gains"]


def changes(before: list[paper.Verdict], after: list[paper.Verdict]) -> list[str]:
    """The claims whose verdict differs between the paper's tuning and both at their best."""
    out = []
    for a, b in zip(before, after, strict=True):
        if a.holds != b.holds:
            out.append(f"{b.preset}: {b.claim}: {'holds' if a.holds else 'fails'} with the paper's gains, "
                       f"{'holds' if b.holds else 'fails'} at their best ({b.detail})")
    return out


def best_text(results: dict[str, sim_core.Result], verdicts: list[paper.Verdict], best: dict[str, AtBest],
              after: list[paper.Verdict]) -> str:
    lines = ["== both at their best: each lane tuned for the lowest IAE within the effort the paper's gains spent "
             "(tv_u and sat_frac no higher than the larger of the two lanes')",
             table(HEADER, best_rows(results, best), left=2)]
    lines.append(f"* {AT_BOUND}")
    lines += [f"[{'holds' if v.holds else 'fails'}] {v.preset}: {v.claim} — {v.detail}" for v in after]
    diff = changes(verdicts, after)
    lines.append(f"{sum(v.holds for v in after)} of {len(after)} claim checks hold at their best; "
                 f"{len(diff)} change" + (":" if diff else "."))
    lines += [f"  {d}" for d in diff]
    return "\n".join(lines)


def _cell(text: str) -> str:
    """Text for a Markdown table cell (a '|' of its own would end the cell)."""
    return text.replace("|", "\\|")


def best_markdown(results: dict[str, sim_core.Result], verdicts: list[paper.Verdict], best: dict[str, AtBest],
                  after: list[paper.Verdict], budget: int) -> str:
    """The report's section "Both at their best"."""
    rows = best_rows(results, best)
    lines = ["", "## Both at their best", "",
             f"Each lane tuned (`pm1r tune`, {budget} candidate runs per lane and case, seed 0) for the lowest IAE "
             "within the effort the paper's gains spent in that case: tv_u and sat_frac no higher than the larger "
             "of the two lanes' under the paper's gains (sat_frac at least 0.01). Then both tuned lanes run side "
             "by side and the paper's claims are checked again.", "",
             "| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    lines += ["", f"\\* {AT_BOUND}", "", "| case | claim | paper's gains | at their best | detail |",
              "|---|---|---|---|---|"]
    for a, b in zip(verdicts, after, strict=True):
        lines.append(f"| {b.preset} | {_cell(b.claim)} | {'holds' if a.holds else 'fails'} | "
                     f"{'holds' if b.holds else 'fails'} | {_cell(b.detail)} |")
    diff = changes(verdicts, after)
    lines += ["", f"{len(diff)} of {len(after)} verdicts change at their best" + (":" if diff else "."), ""]
    lines += [f"- {d}" for d in diff]
    return "\n".join(lines) + "\n"


def best_data(best: dict[str, AtBest], after: list[paper.Verdict]) -> dict[str, Any]:
    return {"cases": {name: {lane: {"best": t.best, "feasible": t.feasible, "evaluations": t.evaluations,
                                    "constraints": [str(c) for c in b.constraints],
                                    "metrics": {k: num(b.result.lanes[lane].metrics[k]) for k in ("iae", "ise",
                                                                                                    "tv_u")}}
                             for lane, t in b.tuned.items()} for name, b in best.items()},
            "claims": [v.to_data() for v in after]}
