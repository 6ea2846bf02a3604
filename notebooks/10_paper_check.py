# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python (uavterrain)
#     language: python
#     name: uavterrain
# ---

# %% [markdown]
# # 10 · Paper check: every published number beside what was reproduced
#
# For a reviewer with an afternoon. Each claim of the paper becomes a check with a kind (a
# direction, an ordering, a trend, a value within a band, the campaign's scale), a tolerance and
# a verdict: holds, does not hold, not shown (inside its noise), or not testable here. The
# verdicts come from the results as measured, with the noise the pipeline measured beside them
# (`uavterrain.report.claims`). Before that, the paper is checked against its own numbers
# (`uavterrain.report.consistency`). Nothing is computed here but arithmetic on the other
# stages' outputs.

# %% tags=["parameters"]
from uavterrain.core.params import load_section

recompute = False  # the runner passes True (see uavterrain.core.stage)
paper_check = load_section("paper_check")
patches = load_section("patches")

# %%
from uavterrain.core.stage import require_current_or_recompute

recompute = require_current_or_recompute("paper_check", recompute)

# %%
import json

import pandas as pd
from IPython.display import Markdown, display

from uavterrain.core import paths
from uavterrain.core.params import load_params
from uavterrain.report import claims as cl
from uavterrain.report import render
from uavterrain.report.assemble import assemble_claims
from uavterrain.report.consistency import check_paper
from uavterrain.report.seeds import apply_seed_agreement, read_seed_claims

results = paths.results_dir()
split = paper_check["split"]


def read_json(name: str) -> dict:
    return json.loads((results / name).read_text(encoding="utf-8"))


cv = read_json("cv/metrics.json")

# %% [markdown]
# ## The paper against its own numbers
# The abstract's percentages recomputed from Table I, the footprints against the camera height
# and IFOV they imply, the drone's GSD against the Mavic's field of view, the image counts
# against frame rates and minutes, the patch count against the distance driven.

# %%
consistency = pd.DataFrame([vars(c) for c in check_paper()])
display(consistency)

# %% [markdown]
# ## The claims, against this run
# Table I cell by cell under the split results are judged on (`paper_check.split`), the
# abstract's averages, the ablations' trends and useful range, the campus findings including
# the closed-loop drives, and the campaign's scale (`uavterrain.report.assemble`).

# %%
measured = assemble_claims(paths.find_root(), split, patches["pois"]["spacing_m"])

# %% [markdown]
# ## Other draws of the simulated world
# On the simulator's recordings, a verdict must also survive other seeds of the world: the
# seed runs of `docs/seeds.md` (`paper_check.seed_claims`, made by `scripts/seeds.py`) with
# the same parameters are consulted, and a "holds" or "does not hold" that one of them does not
# reach becomes "not shown" (`uavterrain.report.seeds`). On a user's own recordings the
# simulator's seeds say nothing and are not consulted.

# %%
params = load_params()
if paths.reads_simulation():
    table, seeds_used = apply_seed_agreement(
        measured, read_seed_claims(paths.project_path(paper_check["seed_claims"])),
        seed=params["sim"]["seed"], params=params)
else:
    table, seeds_used = measured, {"seeds": [], "other_params": [], "flipped": []}
print(render.seeds_line(seeds_used))
display(table[table["key"].isin(seeds_used["flipped"])][["claim", "verdict", "reason"]])
print(render.counts_line(render.split_consistency(table)[0]), "|",
      render.consistency_line(table))
display(table)

# %% [markdown]
# ## Outputs
# `results/claims.csv`; `results/paper_check.json` (the verdict counts and the headline
# numbers, a DVC metric); `reports/paper_check.md`, readable on its own; the README's results
# block and the generated part of docs/results.md (`reports/readme_results.md`,
# `reports/results.md`, spliced in by `make readme`).

# %%
if recompute:
    table.to_csv(results / "claims.csv", index=False)
# every page is rendered from the file as written, as the README's test renders it
table = pd.read_csv(results / "claims.csv", keep_default_na=False)
figures = [f for f in paper_check["figures"] if (paths.figures_dir().parent / f).is_file()]
page = render.render_paper_check(table, cv, figures, seeds_used)
whole = render.whole_row(cv, split)
block = render.render_readme_block(table, whole, paper_check["readme_figure"])
if recompute:
    distance = read_json("ablation_distance.json")["useful_range"].get(split, {})
    campus = read_json("campus_map.json")
    headline = {
        "verdicts": cl.verdict_counts(render.split_consistency(table)[0]),
        "paper_self_consistency": render.consistency_line(table),
        "seeds_consulted": ", ".join(map(str, seeds_used["seeds"])) or "none",
        "verdicts_moved_by_seeds": len(seeds_used["flipped"]),
        "whole_row": render.headline_whole_row(whole),
        "improvement_whole": {m: {k: round(v, 4) for k, v in cell.items()
                                  if k in ("improvement", "ci_low", "ci_high")}
                              for m, cell in ((key.split("/")[1], value) for key, value
                                              in cv.get("bootstrap", {}).items()
                                              if key.startswith(f"{split}/"))},
        "useful_range_m": distance.get("mean_m"),
        "useful_range_folds_crossing": f"{distance.get('folds_crossing', 0)}/"
                                       f"{distance.get('folds', 0)}",
        "campus_driven_ratio_to_baseline": {
            r["metric"]: round(r["ratio_mean"], 3) for r in campus.get("driven", [])
            if isinstance(r, dict)},
    }
    (results / "paper_check.json").write_text(json.dumps(headline, indent=2) + "\n",
                                              encoding="utf-8")
    reports = paths.project_path("reports")
    (reports / "paper_check.md").write_text(page, encoding="utf-8")
    (reports / "readme_results.md").write_text(block + "\n", encoding="utf-8")
    (reports / "results.md").write_text(render.render_results_section(table) + "\n",
                                        encoding="utf-8")
display(Markdown(block))
