"""The reviewer's pages, rendered from the pipeline's outputs: ``reports/paper_check.md``, the
README's results block and the generated part of ``docs/results.md``, and the splice that puts
them into the documents between their markers (``make readme``).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from uavterrain.core.contracts import METRICS
from uavterrain.report.claims import VERDICTS, verdict_counts
from uavterrain.report.errors import ReportError
from uavterrain.report.paper import table1

METRIC_NAMES = {"m_z": "M_z", "m_omega": "M_ω", "m_p": "M_p"}
README_MAX_LINES = 12
#: (document, start marker, end marker, rendered file under reports/)
SPLICES = (("README.md", "<!-- results:start -->", "<!-- results:end -->", "readme_results.md"),
           ("docs/results.md", "<!-- claims:start -->", "<!-- claims:end -->", "results.md"))
CAVEAT = ("Results come from the simulated field site of docs/simulator.md unless real "
          "recordings were supplied (`data.raw_dir`).")


def _fmt(value: Any) -> str:
    """A cell as text: numbers (also as a CSV gives them back, as strings) to 4 significant
    digits, anything else as it is.

    >>> _fmt(21.36823166234931), _fmt("23.400000000000002"), _fmt("rank 2"), _fmt(7536)
    ('21.37', '23.4', 'rank 2', '7536')
    """
    if value is None:
        return ""
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            return value
        return value if "." not in value else f"{number:.4g}"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def whole_row(cv: Mapping[str, Any], split: str = "spatial") -> pd.DataFrame:
    """Table I's Whole row, the paper's beside this run's (RMSE on normalised labels), one row
    each: ``source`` then ``<metric> <view>`` columns; a metric this run lacks is left blank."""
    paper = table1()
    paper = paper[paper["experiment"] == "whole"].set_index(["metric", "view"])["rmse"]
    ours = cv.get("rmse", {}).get(split, {}).get("whole", {})
    rows = [{"source": "paper (random split, 5 folds)"},
            {"source": f"here ({split} split, {_folds(ours)} folds)"}]
    for metric in METRICS:
        for view in ("ugv", "uav"):
            column = f"{METRIC_NAMES[metric]} {view.upper()}"
            rows[0][column] = f"{paper[(metric, view)]:.4f}"
            cell = ours.get(view, {}).get(metric)
            rows[1][column] = "" if cell is None else f"{cell['rmse']:.4f}"
    return pd.DataFrame(rows)


def _folds(ours: Mapping[str, Any]) -> str:
    for view in ours.values():
        for cell in view.values():
            if "folds" in cell:
                return str(cell["folds"])
    return "?"


def markdown_table(frame: pd.DataFrame) -> str:
    """A GitHub markdown table of ``frame`` (cells as text, ``|`` escaped).

    >>> print(markdown_table(pd.DataFrame({"a": [1], "b": ["x|y"]})))
    | a | b |
    |---|---|
    | 1 | x\\|y |
    """
    def cell(v: Any) -> str:
        return _fmt(v).replace("|", "\\|").replace("\n", " ")
    lines = ["| " + " | ".join(map(str, frame.columns)) + " |",
             "|" + "---|" * len(frame.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |"
              for row in frame.itertuples(index=False)]
    return "\n".join(lines)


def counts_line(claims: pd.DataFrame) -> str:
    """``3 hold · 9 do not hold · …`` from the verdict counts."""
    counts = verdict_counts(claims)
    return " · ".join(f"{counts[v]} {v}" for v in VERDICTS)


def split_consistency(claims: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The claims checked against this run, and the paper's checks against its own numbers."""
    own = claims["kind"] == "consistency"
    return claims[~own], claims[own]


def consistency_line(claims: pd.DataFrame) -> str:
    _, own = split_consistency(claims)
    return (f"the paper against its own numbers: {int((own['verdict'] == 'holds').sum())} of "
            f"{len(own)} hold")


def whole_row_from_headline(headline: Mapping[str, Any]) -> pd.DataFrame:
    """:func:`whole_row` as ``results/paper_check.json`` keeps it (``whole_row``)."""
    rows = headline["whole_row"]
    return pd.DataFrame([{"source": source, **cells} for source, cells in rows.items()])


def headline_whole_row(whole: pd.DataFrame) -> dict[str, dict[str, str]]:
    """The inverse of :func:`whole_row_from_headline`, for ``results/paper_check.json``."""
    return {row["source"]: {k: v for k, v in row.items() if k != "source"}
            for row in whole.to_dict(orient="records")}


def render_readme_block(claims: pd.DataFrame, whole: pd.DataFrame, figure: str) -> str:
    """The README's results block (at most :data:`README_MAX_LINES` lines) from the claims and
    :func:`whole_row`; the same from ``results/claims.csv`` and ``results/paper_check.json``."""
    reproduced, _ = split_consistency(claims)
    lines = [f"**Paper check** ([reports/paper_check.md](reports/paper_check.md)), "
             f"{len(reproduced)} claims against this run: {counts_line(reproduced)}; "
             f"{consistency_line(claims)}. {CAVEAT}", "",
             markdown_table(whole), "",
             f"![Fig. 5, the campus maps with their paths]({figure})"]
    text = "\n".join(lines)
    if len(text.splitlines()) > README_MAX_LINES:
        raise ReportError(f"the README block has {len(text.splitlines())} lines, more than "
                          f"{README_MAX_LINES}")
    return text


def seeds_line(used: Mapping[str, Any] | None) -> str:
    """Which other seeds of the simulated world the verdicts were held to
    (:func:`uavterrain.report.seeds.apply_seed_agreement`), and how many they moved."""
    used = used or {}
    seeds, other, moved = used.get("seeds", []), used.get("other_params", []), used.get(
        "flipped", [])
    if seeds:
        line = (f"Held to seeds {', '.join(map(str, seeds))} of the simulated world "
                f"(docs/seeds.md): {len(moved)} verdict{'s' if len(moved) != 1 else ''} "
                "moved to not shown because a seed did not reach it.")
    else:
        line = "No other seed of the simulated world was consulted."
    if other:
        line += (f" Seed runs {', '.join(map(str, other))} were made with other parameters and "
                 "are not consulted (rerun scripts/seeds.py).")
    return line


def render_paper_check(claims: pd.DataFrame, cv: Mapping[str, Any],
                       figures: Sequence[str], seeds: Mapping[str, Any] | None = None) -> str:
    """``reports/paper_check.md``: readable on its own; ``seeds`` is what
    :func:`uavterrain.report.seeds.apply_seed_agreement` consulted."""
    parts = ["# Paper check: every published claim beside what this pipeline reproduced", "",
             CAVEAT + " Verdicts come from the results as measured: a result inside its noise "
             "(a bootstrap interval straddling zero, a trend whose sign differs between folds, "
             "a driven comparison that goes both ways over the start/goal pairs, a verdict "
             "another seed of the simulated world does not reach) is \"not shown\".",
             "", f"**Verdicts** against this run: {counts_line(split_consistency(claims)[0])}; "
             f"{consistency_line(claims)}. {seeds_line(seeds)}", "", "## Table I, Whole row", "",
             markdown_table(whole_row(cv)), "", "## The claims, against this run", "",
             markdown_table(split_consistency(claims)[0][["claim", "where", "published",
                                                          "reproduced", "verdict", "reason"]]),
             "", "## The paper against its own numbers", "",
             markdown_table(split_consistency(claims)[1][["claim", "where", "published",
                                                          "reproduced", "tolerance", "verdict",
                                                          "reason"]]), ""]
    parts += ["## Figures", ""] + [f"![{Path(f).stem}](../{f})" for f in figures] + [""]
    return "\n".join(parts)


def render_results_section(claims: pd.DataFrame) -> str:
    """The generated part of ``docs/results.md``: the verdict counts and the claims table."""
    reproduced, _ = split_consistency(claims)
    return "\n".join([f"**Verdicts** (`results/claims.csv`, made by `make repro`, stage "
                      f"`paper_check`): {counts_line(reproduced)}; {consistency_line(claims)}.",
                      "", markdown_table(claims[["claim", "where", "kind", "published",
                                                 "reproduced", "verdict"]])])


def splice(document: str, start: str, end: str, block: str) -> str:
    """``document`` with the text between the ``start`` and ``end`` markers replaced by
    ``block``.

    >>> splice("a\\n<!-- s -->\\nold\\n<!-- e -->\\nb", "<!-- s -->", "<!-- e -->", "new")
    'a\\n<!-- s -->\\nnew\\n<!-- e -->\\nb'
    """
    if document.count(start) != 1 or document.count(end) != 1:
        raise ReportError(f"the document needs exactly one {start} and one {end}")
    head, rest = document.split(start)
    _, tail = rest.split(end)
    return f"{head}{start}\n{block.strip()}\n{end}{tail}"


def splice_documents(root: Path) -> list[Path]:
    """Put the rendered blocks of ``reports/`` into README.md and docs/results.md."""
    changed = []
    for document, start, end, rendered in SPLICES:
        source = root / "reports" / rendered
        if not source.is_file():
            raise ReportError(f"{source} is missing: run `dvc repro paper_check` first")
        path = root / document
        text = path.read_text(encoding="utf-8")
        new = splice(text, start, end, source.read_text(encoding="utf-8"))
        if new != text:
            path.write_text(new, encoding="utf-8")
            changed.append(path)
    return changed


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="splice the paper check's rendered blocks "
                                                 "into README.md and docs/results.md")
    parser.add_argument("--root", type=Path, default=Path.cwd())
    args = parser.parse_args(argv)
    for path in splice_documents(args.root):
        print(f"updated {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
