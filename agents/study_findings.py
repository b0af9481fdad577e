"""The README's findings on the grid world as counts over the archive, each with the claim it backs checked.

The README sums the study up in a few sentences ("SAC at k = 5 overestimates in every seed", "no RAVL run
with eta >= 0.1 learned at the paper's goal"). Written by hand, their counts went stale as runs landed. Here
each finding is a rule over run specs (which archived runs it speaks of), the verdict it is about, and what
the README says of it: `all` (every matching seed has the verdict), `none` (no seed has it) or `count` (the
README quotes "k of n seeds", which the finding carries as `quoted` and which must equal the archive's
count). `findings_table` pools the per-seed verdicts of `agents.study_verdicts` over the matching runs and
says whether each claim still holds; the README's table is a generated block (`<!-- generated: --verdicts
--findings -->`, refreshed by `make study-docs`), and a test fails when a newly archived run breaks a claim,
so the words must change with the data, not drift from it. What the test cannot see is whether a rule
matches its sentence: each row prints its rule in words and how many settings it pooled.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .gridworld import GridRunSpec
from .study_verdicts import VERDICTS, setting_rows

_PAPER_GOAL = GridRunSpec().goal  # (4, 8): y = 8 lies beyond the 5-step reach box, inside the 10-step one
_TABLE6_RETAIN = GridRunSpec().buffer_retain_epochs  # table 6's 5-epoch buffer
CLAIMS = ("all", "none", "count")


@dataclass(frozen=True)
class Finding:
    key: str  # the row's letter, cited by the README's prose
    runs: str  # which runs, in words
    match: Callable[[GridRunSpec], bool]
    verdict: str  # the verdict the claim is about (one of study_verdicts.VERDICTS)
    claim: str  # all | none | count
    quoted: tuple[int, int] | None = None  # (k, n) of a count claim: the README says "k of n seeds"
    # Which implementation the row speaks of: eor's SAC update order and init (the default), or CORL's (`--corl`
    # runs, the study's `corl` group). A rule never pools the two.
    corl: bool = False

    def __post_init__(self):
        if self.verdict not in VERDICTS or self.claim not in CLAIMS:
            raise ValueError(f"finding {self.key}: verdict must be one of {VERDICTS} and claim one of {CLAIMS}, "
                             f"got {self.verdict!r}, {self.claim!r}")
        if (self.claim == "count") != (self.quoted is not None):
            raise ValueError(f"finding {self.key}: a count claim, and only one, carries quoted=(k, n), the numbers "
                             f"the README quotes; got claim {self.claim!r} with quoted={self.quoted!r}")
        if self.quoted is not None and not (len(self.quoted) == 2 and 0 <= self.quoted[0] <= self.quoted[1]):
            raise ValueError(f"finding {self.key}: quoted must be (k, n) with 0 <= k <= n, got {self.quoted!r}")


def _auto(s: GridRunSpec) -> bool:
    """Auto-tuned alpha (to any target entropy) and table 6's buffer."""
    return s.alpha is None and s.buffer_retain_epochs == _TABLE6_RETAIN


def _sac_k5(s: GridRunSpec) -> bool:
    return s.agent == "sac" and s.k == 5 and s.goal == _PAPER_GOAL and _auto(s)


def _oracle_k10_w256(s: GridRunSpec) -> bool:
    return s.agent == "oracle" and s.k == 10 and s.hidden == 256 and s.goal == _PAPER_GOAL and _auto(s)


def _oracle_near_goal(s: GridRunSpec) -> bool:
    return s.agent == "oracle" and s.goal == (2.0, 4.0)


def _oracle_k10_ret50(s: GridRunSpec) -> bool:
    return s.agent == "oracle" and s.k == 10 and s.buffer_retain_epochs == 50 and s.goal == _PAPER_GOAL


def _oracle_k10_a001(s: GridRunSpec) -> bool:
    return (s.agent == "oracle" and s.k == 10 and s.alpha == 0.01 and not s.soft_patch
            and s.buffer_retain_epochs == _TABLE6_RETAIN and s.goal == _PAPER_GOAL)


def _oracle_other(s: GridRunSpec) -> bool:
    named = (_oracle_k10_w256, _oracle_near_goal, _oracle_k10_ret50, _oracle_k10_a001)
    return s.agent == "oracle" and not any(rule(s) for rule in named)


def _ravl_near_goal(s: GridRunSpec, n: int) -> bool:
    return s.agent == "ravl" and s.eta >= 0.1 and s.goal == (2.0, 4.0) and s.num_critics == n


def _k10_n3(s: GridRunSpec) -> bool:
    return (s.agent == "ravl" and s.num_critics == 3 and s.k == 10 and s.hidden == 64 and s.num_rollouts == 50_000
            and s.updates_per_epoch == 1000 and s.goal == _PAPER_GOAL and _auto(s))


# Sub-rows (a1, c1...) carry the counts the README's prose quotes inside a row's sentence.
FINDINGS = (
    Finding("a", "SAC, k = 5, the paper's goal, auto alpha, table 6's buffer (any width, rollouts, updates, bf16)",
            _sac_k5, "overestimating", "all"),
    Finding("a1", "the same runs (mean Q within [-10, 100] throughout)", _sac_k5, "bounded", "count", (4, 15)),
    Finding("b", "SAC, k = 5, goal (2, 4) inside the reach box",
            lambda s: s.agent == "sac" and s.k == 5 and s.goal == (2.0, 4.0), "both", "all"),
    Finding("c", "SAC-OraclePatch, every archived setting (k = 5 and 10, widths 64 and 256, every variant)",
            lambda s: s.agent == "oracle", "bounded", "all"),
    Finding("c1", "SAC-OraclePatch, k = 10, width 256, auto alpha (`--preset paper`)",
            _oracle_k10_w256, "learned", "count", (2, 3)),
    Finding("c2", "SAC-OraclePatch, goal (2, 4)", _oracle_near_goal, "learned", "count", (3, 3)),
    Finding("c3", "SAC-OraclePatch, k = 10, a 50-epoch buffer (50 or 100 epochs, any patch schedule)",
            _oracle_k10_ret50, "learned", "count", (3, 6)),
    Finding("c4", "SAC-OraclePatch, k = 10, alpha fixed at 0.01, table 6's buffer",
            _oracle_k10_a001, "learned", "count", (1, 3)),
    Finding("c5", "SAC-OraclePatch, every other setting (k = 5 at the paper's goal; k = 10 at width 64 with "
                  "table 6's buffer, alpha auto or 0.1, any entropy target or patch)",
            _oracle_other, "learned", "count", (1, 33)),
    Finding("d", "SAC, k = 10, width 256, auto alpha (`--preset paper`)",
            lambda s: s.agent == "sac" and s.k == 10 and s.hidden == 256 and s.goal == _PAPER_GOAL and _auto(s),
            "both", "all"),
    Finding("e", "SAC, k = 10, width 64, 50,000 rollouts, 1,000 updates, auto alpha",
            lambda s: (s.agent == "sac" and s.k == 10 and s.hidden == 64 and s.num_rollouts == 50_000
                       and s.updates_per_epoch == 1000 and s.goal == _PAPER_GOAL and _auto(s)),
            "learned", "count", (1, 3)),
    Finding("f", "RAVL with eta >= 0.1, the paper's goal (every N, k, width, variant)",
            lambda s: s.agent == "ravl" and s.eta >= 0.1 and s.goal == _PAPER_GOAL, "learned", "none"),
    Finding("g", "RAVL with eta >= 0.1, N = 10, goal (2, 4)",
            lambda s: _ravl_near_goal(s, 10), "learned", "count", (2, 3)),
    Finding("g1", "the same runs", lambda s: _ravl_near_goal(s, 10), "bounded", "none"),
    Finding("g2", "RAVL with eta >= 0.1, N = 3, goal (2, 4)", lambda s: _ravl_near_goal(s, 3), "learned", "none"),
    Finding("h", "RAVL / SAC-N with N = 10, auto alpha, table 6's buffer, the paper's goal (any eta, k, width)",
            lambda s: s.agent == "ravl" and s.num_critics == 10 and s.goal == _PAPER_GOAL and _auto(s),
            "learned", "none"),
    Finding("i", "SAC and SAC-N (N = 10, eta = 0), k = 10, alpha fixed at 0.1",
            lambda s: (s.k == 10 and s.alpha == 0.1 and s.goal == _PAPER_GOAL
                       and (s.agent == "sac" or (s.agent == "ravl" and s.num_critics == 10 and s.eta == 0))),
            "both", "all"),
    Finding("i1", "RAVL with eta > 0 (N = 3, 5, 10), k = 10, alpha fixed at 0.1",
            lambda s: (s.agent == "ravl" and s.eta > 0 and s.k == 10 and s.alpha == 0.1
                       and s.goal == _PAPER_GOAL), "learned", "count", (3, 23)),
    Finding("j", "RAVL N = 3, eta = 0.01, k = 10, width 64, 50,000 rollouts, 1,000 updates, auto alpha",
            lambda s: _k10_n3(s) and s.eta == 0.01, "learned", "count", (10, 20)),
    Finding("k", "the same with eta = 0 (SAC-N with 3 critics)",
            lambda s: _k10_n3(s) and s.eta == 0.0, "learned", "count", (8, 20)),
    # CORL's EDAC update order and init (the corl group): does either open finding depend on eor's departures?
    Finding("l", "RAVL (N = 10, eta = 1), the paper's goal, k = 5 and 10, auto alpha",
            lambda s: s.agent == "ravl" and s.num_critics == 10 and s.eta == 1.0 and s.goal == _PAPER_GOAL
            and _auto(s), "learned", "none", corl=True),
    Finding("l1", "the same runs", lambda s: s.agent == "ravl" and s.num_critics == 10 and s.eta == 1.0
            and s.goal == _PAPER_GOAL and _auto(s), "bounded", "all", corl=True),
    Finding("m", "SAC and RAVL (N = 3, eta = 1), k = 5, the paper's goal, auto alpha",
            lambda s: s.k == 5 and s.num_critics in (2, 3) and s.goal == _PAPER_GOAL and _auto(s),
            "overestimating", "all", corl=True),
    Finding("n", "SAC, k = 10, width 64, auto alpha",
            lambda s: s.agent == "sac" and s.k == 10 and s.hidden == 64 and _auto(s), "learned", "count", (1, 3),
            corl=True),
)


def finding_counts(root: Path, findings: tuple[Finding, ...] = FINDINGS) -> list[dict]:
    """Per finding: the seeds its rule matches under `root`, how many have each verdict, and whether its
    claim holds (a claim over no runs does not: nothing backs it)."""
    settings = [(GridRunSpec.from_json(r["_spec"]), r) for r in setting_rows(root)]
    out = []
    for f in findings:
        hits = [r for spec, r in settings if f.match(spec) and spec.corl == f.corl]
        n = sum(r["n"] for r in hits)
        counts = {v: sum(r[f"_{v}"] for r in hits) for v in VERDICTS}
        k = counts[f.verdict]
        holds = n > 0 and {"all": k == n, "none": k == 0, "count": (k, n) == f.quoted}[f.claim]
        out.append({"finding": f, "n": n, "settings": len(hits), **counts, "holds": holds})
    return out


def findings_table(root: Path, findings: tuple[Finding, ...] = FINDINGS) -> str:
    """The markdown table of `finding_counts`."""
    head = ("row | runs | settings | seeds | " + " | ".join(VERDICTS) + " | the README says | holds")
    md = ("Counts are seeds of the archived runs each row's rule matches (agents/study_findings.py); verdicts "
          "as in `--verdicts`. Rows marked CORL are of `--corl` runs (CORL's EDAC update order and init); the "
          "others never include them.\n\n| " + head + " |\n|" + "---|" * (len(VERDICTS) + 6) + "\n")
    for c in finding_counts(root, findings):
        f = c["finding"]
        says = {"all": f"{f.verdict} in every seed", "none": f"{f.verdict} in no seed",
                "count": f"{f.verdict} in {f.quoted[0]} of {f.quoted[1]} seeds" if f.quoted else ""}[f.claim]
        runs = f.runs + (" [CORL]" if f.corl else "")
        cells = [f.key, runs, str(c["settings"]), str(c["n"]), *(str(c[v]) for v in VERDICTS), says,
                 "yes" if c["holds"] else "**no**"]
        md += "| " + " | ".join(cells) + " |\n"
    done, planned = study_progress(root)
    return md + (f"\nThe archive holds {done} of the {planned} runs of `--preset study`"
                 + (f"; {'the other one is' if planned - done == 1 else f'the other {planned - done} are'} listed by "
                    "`eor reproduce gridworld --preset study --pending`."
                    if done < planned else ": the study is complete.") + "\n")


def study_progress(root: Path) -> tuple[int, int]:
    """(finished runs under `root`, runs) of the study's list (agents.gridworld_study)."""
    from .gridworld_study import study_specs
    from .study_claims import is_archived

    specs = study_specs()
    return sum(is_archived(root, spec) for _, spec in specs), len(specs)
