"""results.md: the sections of a report, from a benchmark root, the copy of its records beside a report, or
a single evaluation (a benchmark of one block). Every number is computed from the records (vla.report.
analysis); this module orders the sections, draws the figures and writes the file."""

from __future__ import annotations

import json
from pathlib import Path

from vla.eval.stats import summarize
from vla.protocol import CENSORED_SHARE
from vla.report.analysis import Analysis, base_success, wall_seconds
from vla.report.checks import entropy_profiles, near_cap_counts
from vla.report.context import (
    cells_table,
    grid_table,
    performance_tables,
    pilot_tables,
    primary_table,
)
from vla.report.figures import (
    chunk_size_heatmap,
    entropy_profile,
    success_vs_chunk_size,
    success_vs_samples,
    suite_success,
)
from vla.report.hypotheses import Tests, cell_tests, held_out_parts, run_tests
from vla.report.sources import Run, copy_records, is_benchmark_root, load_run, read_performance
from vla.report.suites import samples_points, suite_rows, suite_table
from vla.report.summary import incomplete_cells, results_json, suite_groups
from vla.report.tables import (
    aac_terms,
    ablation_table,
    comparison_table,
    cost_table,
    entropy_profile_table,
    entropy_verdict,
    equal_compute,
    near_cap_table,
    seed_spread,
    success_table,
    verdict,
)
from vla.utils.io import atomic_path, joined_output_dir

SUCCESS_NOTE = (
    "%, Wilson 95% interval per cell (n paired episodes per cell in the header); the average over "
    "the tasks where a comparison is made, with a 95% bootstrap interval that resamples seed "
    "blocks (training seed x noise seed) and then episodes within them (one draw of blocks for all tasks "
    "when they share them). "
    "The best of each task, and of the average, in bold."
)
COMPARISON_NOTE = (
    "Pooled over the tasks where a comparison is made. First the best fixed h of that condition "
    "(chosen on these same episodes, which favours it), then h = 16, then the rest. Difference = "
    "first minus second, task-averaged, with the seed-block bootstrap interval. Holm's correction "
    "runs over every test in this table. MDD: the smallest difference this many pairs detects "
    "(alpha 0.05, power 0.8) at the observed discordant rate. The counts, McNemar p and MDD pool the "
    "pairs of all compared tasks, the difference averages over tasks (the same when one task is "
    "compared). McNemar treats pairs as independent given the policy; pairs of one training seed "
    "share its weights, so p speaks for these trained policies, the interval (over seed blocks) a "
    "little more widely."
)
PRIMARY_NOTE = (
    "The tests named before the run ({registration}), on the cells of the {seed_set} seed set only. "
    "Averaged over cells: the mean over (task, condition) cells of each cell's paired difference, each "
    "cell weighing the same (a task with two conditions counts twice), a bootstrap interval that resamples "
    "pairs within cells (not seed blocks: narrower than the per-cell intervals), and the stratified "
    "sign-flip test (signs flipped within each cell). "
    "Per cell: the seed-block bootstrap interval and exact McNemar, and Holm's correction over the "
    "{cells} distinct per-cell tests of all the registered tests (a cell two tests compare against the same "
    "arm counts once): the p a per-cell claim may quote, since only the cell means were registered."
)
ENTROPY_NOTE = (
    "AAC's per-step action entropy E(t) of its N samples (normalized actions), averaged over replans, at "
    "t = 0..H-1, for all replans and by what the executed chunk does with the gripper: approach (open "
    "throughout), contact (it opens or closes) and transport (closed throughout). Records from before the "
    "phase label have the `all` row only. Three measures of a rise along the chunk: the least-squares slope "
    "per step of the mean curve, the mean over replans of E(H-1) - E(0), and the share of replans whose "
    "E(H-1) exceeds their E(0); a profile is `rising` only when all three agree (slope > 0, mean difference "
    "> 0, more than half the replans rising), `falling` when none does, else `mixed`. What this entropy "
    "measures, cause by cause: docs/entropy/README.md (scripts/entropy_study.py)."
)
NEAR_CAP_NOTE = (
    "Successes in the last {share:.0%} of the rollout cap they ran under, out of each strategy's successes "
    "(the cap: the grid's `horizons` with the part's over them). Successes there say the cap may cut "
    "longer ones off, and a cut-off success is counted as a failure, against the slower strategies; "
    "`register=true` refuses a pilot with one (`vla.protocol.check_uncensored`)."
)
SUITE_NOTE = (
    "One policy serves each suite's tasks: success averaged over its tasks (each task and training seed "
    "weighing the same), with the seed-block bootstrap interval; `best_fixed_pilot` is the fixed h the "
    "pilot chose for the suite, on sampled states only, while a published best fixed h is the best of its "
    "fixed rows on its own test episodes. The ordering line reads AAC >= best fixed h >= h = 16 in each "
    "column. `all suites`: ours, the mean of the tabled suites' rates (each suite weighing the same), "
    "beside the published rates averaged over the same suites (the published best fixed h is then the best "
    "of those averages)."
)
CELLS_NOTE = (
    "Success at fixed h = 16 of the policy each cell evaluates, on the tabled states; the protocol wants "
    "every primary cell between 50% and 90%, where a paired difference carries information."
)
PILOT_NOTE = (
    "Computed from the pilot seed set's records only (`vla.protocol.pilot_choices`; "
    "`scripts/benchmark.py choose=true` prints them and `register=true` refuses a grid whose choices "
    "differ)."
)
SEED_NOTE = (
    "Each block has its own initial states, so a column differs from another by the policy's noise, "
    "the states and (across T) the trained weights."
)


def run_header(run: Run, command: str = "", actual: dict | None = None) -> list[str]:
    """How to reproduce the run and how long it took (invocations.json), and its grid (grid.json); a run
    short of its plan says so first, because every number below it is then partial."""
    invocations = run.invocations
    command = command or next((i["command"] for i in reversed(invocations) if i.get("command")), "")
    lines = []
    short = incomplete_cells(run, actual or {})
    if short:
        lines += [
            f"**Incomplete run: {len(short)} cell(s) have fewer paired episodes than planned "
            f"({'; '.join(short)}). The numbers below cover what has run; rerun the command to finish it.**",
            "",
        ]
    if command:
        lines.append(f"Reproduce with `{command}` (resumable: rerun it after an interruption).")
    if invocations:
        hours = wall_seconds(invocations) / 3600
        notes = "; ".join(
            f"{i['seconds'] / 60:.0f} min{': ' + i['note'] if i.get('note') else ''}" for i in invocations
        )
        lines.append(
            f"Wall time of the run: {hours:.2f} h while at least one invocation ran (overlaps counted once, "
            f"the gaps between invocations not at all), over {len(invocations)} invocation(s) ({notes})."
        )
    lines.append("")
    if run.grid is not None and "deviations" in run.grid:  # a run that named its registration
        found = run.grid["deviations"]
        lines += [
            f"Registration: `{run.grid['registration']}`. "
            + ("No deviation from the registration." if not found else f"{len(found)} deviation(s) from it:"),
            *[f"- {d}" for d in found],
            "",
        ]
    if run.grid is not None:
        lines += grid_table(run.grid, actual, run.parts)
    return lines


def figure_lines(a: Analysis, figures: Path) -> list[str]:
    lines = []
    fixed = a.fixed_strategies()
    for condition in a.conditions():
        for t in a.compared_tasks(condition):
            summary = summarize([e.result for s in a.strategies() for e in a.by[(condition, t, s)]])
            if fixed and any(s in summary for s in fixed):
                path = success_vs_chunk_size(
                    summary,
                    figures / f"success_vs_h_{condition}_{t}.png",
                    {s: h for s, h in fixed.items() if s in summary},
                    f"{t} ({condition}): success vs fixed h",
                )
                lines.append(f"![{t} {condition} success vs h](figures/{path.name})")
            recs = [r for _, r in a.records[(condition, t, a.aac)]] if a.aac else []
            if len({r.chunk_size for r in recs}) > 1:
                path = chunk_size_heatmap(
                    recs,
                    figures / f"heatmap_{condition}_{t}_aac.png",
                    a.horizon,
                    f"{t} ({condition}) / aac: chunk sizes over the episode",
                )
                lines.append(f"![{t} {condition} aac heatmap](figures/{path.name})")
    return [*lines, ""]


def samples_figures(a: Analysis, groups: dict[str, list[str]], figures: Path) -> list[str]:
    """Success against samples per episode, per condition and suite (or over the compared tasks)."""
    lines = []
    for condition in a.conditions():
        for name, tasks in (groups or {"compared tasks": a.compared_tasks(condition)}).items():
            points = samples_points(a, condition, [t for t in tasks if t in a.tasks(condition)])
            if not points:
                continue
            slug = name.replace(" ", "_")
            path = success_vs_samples(
                points, figures / f"success_vs_samples_{condition}_{slug}.png", f"{name} ({condition})"
            )
            lines.append(f"![{name} {condition} success vs samples](figures/{path.name})")
    return [*lines, ""]


def suite_figures(rows: list[dict], figures: Path) -> list[str]:
    """The suite table as bars, one figure per condition, the published rates marked on their bars."""
    lines = []
    for condition in dict.fromkeys(r["condition"] for r in rows):
        mine = [r for r in rows if r["condition"] == condition]
        if any("success" in r for r in mine):
            path = suite_success(
                mine, figures / f"suite_success_{condition}.png", f"success per suite ({condition})"
            )
            lines.append(f"![{condition} success per suite](figures/{path.name})")
    return [*lines, ""] if lines else []


def entropy_figures(profiles: list[dict], figures: Path) -> list[str]:
    lines = []
    for condition, task in dict.fromkeys((p["condition"], p["task"]) for p in profiles):
        rows = [p for p in profiles if (p["condition"], p["task"]) == (condition, task)]
        path = entropy_profile(
            rows, figures / f"entropy_profile_{condition}_{task}.png", f"{task} ({condition})"
        )
        lines.append(f"![{task} {condition} entropy profile](figures/{path.name})")
    return [*lines, ""]


def pilot_section(root: Path, run, seed_set: str | None = None) -> tuple[list[str], dict | None]:
    """For a grid with pilot parts: the section on every choice the main run took from the pilot, and
    those choices (`vla.protocol.pilot_choices`)."""
    from vla.protocol import CHOSEN, censored_pilots, check_pilot_caps, pilot_choices

    parts = (run.grid or {}).get("parts") or {}
    if not any(p.get("seed_set") == "pilot" for p in parts.values()):
        return [], None
    chosen = pilot_choices(root, run.grid)
    horizons = run.grid.get("horizons") or {}
    try:
        caps = check_pilot_caps(root, parts, horizons)
    except ValueError as err:
        caps = str(err).replace("\n", " ")
    censored = censored_pilots(root, parts, horizons)
    from vla.report.sources import report_parts

    tabled = report_parts(root, parts, seed_set)
    sets = sorted({parts[n].get("seed_set") or "none" for n in tabled})
    where = f"The tables after this section pool the parts {tabled} (seed set {', '.join(sets)})."
    lines = ["## Pilot: what the main run took from it", "", f"{PILOT_NOTE} {where}", ""]
    return [*lines, *pilot_tables(chosen, caps, censored)], {k: chosen[k] for k in CHOSEN}


def build(
    a: Analysis,
    tests: Tests,
    out_dir: Path,
    header: list[str],
    performance: list[str],
    pilot: list[str] = (),
) -> str:
    lines: list[str] = ["# Results", "", *header, *pilot]
    if a.dropped:
        lines += [
            f"**{a.dropped} initial state(s) left out of every table**: an env worker kept dying there, so "
            "at least one strategy has no outcome, and the state is dropped for all of them (pairs stay pairs).",
            "",
        ]
    if tests.primary:
        grid, parts = a.run.grid or {}, (a.run.grid or {}).get("parts") or {}
        sets = sorted({(parts.get(n) or {}).get("seed_set") for n in held_out_parts(a)})
        note = PRIMARY_NOTE.format(
            registration=grid.get("registration") or "no registration",
            seed_set=", ".join(sets),
            cells=len(cell_tests(tests.primary)),
        )
        lines += ["## Primary tests (registered)", "", note, "", *primary_table(tests.primary)]
        lines += ["## Cells: the base policy's regime", "", CELLS_NOTE, "", *cells_table(base_success(a))]
    for condition in a.conditions():
        if not a.tasks(condition):
            continue  # only ablation variants ran there
        lines += [f"## Success rate: `{condition}`", "", SUCCESS_NOTE, "", *success_table(a, condition)]
    groups = suite_groups(a)
    if groups:
        published = (a.run.grid or {}).get("published") or {}
        note = SUITE_NOTE + (
            f" Published: {published['source']}. {published.get('note', '')}" if published else ""
        )
        lines += ["## Success per suite, beside the published row", "", note.strip(), ""]
        rows = suite_rows(a, groups, published)
        lines += [*suite_table(rows, published, a.horizon), *suite_figures(rows, out_dir / "figures")]
    near = near_cap_table(near_cap_counts(a))
    if near:
        lines += ["## Successes near the cap", "", NEAR_CAP_NOTE.format(share=CENSORED_SHARE), "", *near]
    lines += ["## Paired comparisons: AAC against every other strategy", "", COMPARISON_NOTE, ""]
    lines += comparison_table(tests.comparisons, tests.holm)  # Holm over this table's tests
    if tests.against_best:
        holm = {id(c): h for c, h in zip(tests.comparisons, tests.holm, strict=True)}
        verdicts = [
            verdict(c, a.compared_tasks(c.condition), holm.get(id(c))) for c in tests.against_best.values()
        ]
        lines += ["Verdict, computed from the rows above:", "", *verdicts, ""]
    lines += ["## Success at equal compute (samples drawn per episode)", "", *equal_compute(a)]
    lines += samples_figures(a, groups, out_dir / "figures")
    lines += [
        "## Seed blocks: success per training seed T and noise seed N",
        "",
        SEED_NOTE,
        "",
        *seed_spread(a),
    ]
    lines += ["## Which term set AAC's chunk size", "", *aac_terms(a)]
    profiles = entropy_profiles(a)
    if profiles:
        lines += ["## Action entropy along the chunk", "", ENTROPY_NOTE, "", entropy_verdict(profiles), ""]
        lines += [*entropy_profile_table(profiles), *entropy_figures(profiles, out_dir / "figures")]
    by_n, by_alpha = a.ablation_series("num_samples"), a.ablation_series("alpha")
    if len(by_n) > 1:
        lines += ["## Ablation: number of samples N (alpha = 3)", "", *ablation_table(a, by_n)]
    if len(by_alpha) > 1:
        lines += ["## Ablation: alpha (N = 20)", "", *ablation_table(a, by_alpha)]
    lines += ["## Inference cost (measured inside the rollouts, two evaluations sharing 2 cores)", ""]
    lines += [*cost_table(a), *performance, "## Figures", "", *figure_lines(a, out_dir / "figures")]
    return "\n".join(lines) + "\n"


REPORT_NAMES = ("results.md", "results.json", "figures", "records")  # what write_report writes


def is_legacy_report(path: Path) -> bool:
    """A report written before output markers existed: results.md beside results.json or probe.json."""
    return (path / "results.md").is_file() and any(
        (path / n).is_file() for n in ("results.json", "probe.json")
    )


def write_report(
    root: str | Path,
    out_dir: str | Path,
    command: str = "",
    copy: bool = True,
    seed_set: str | None = None,
    meta_dir: str | Path | None = None,
    overwrite: bool = False,
    alongside: bool = False,
) -> str:
    """results.md and results.json (and figures/, and for a benchmark records/ with its perf/) in
    `out_dir` from `root`; of a grid with seed sets, the tables cover `seed_set` (default: main once it
    has records, `sources.report_parts`); the grid's grid.json and invocations.json are in `meta_dir`
    (default: `root`, or its records/ copy). `out_dir` must be new, empty or a previous report (replaced
    only with `overwrite`): a folder of other files is refused, never written into, unless `alongside`
    lets the report join them (docs/libero beside its README and registration) where its names are free."""
    root, out_dir = Path(root), Path(out_dir)
    names = REPORT_NAMES if alongside else ()
    with joined_output_dir(out_dir, "report", names, overwrite, recognise=is_legacy_report):
        copies = (out_dir.resolve(), (out_dir / "records").resolve())
        in_place = root.resolve() in copies  # rebuilt from the copy
        if copy and not in_place and is_benchmark_root(root):
            root, meta_dir = copy_records(root, out_dir, meta_dir, seed_set), None  # the copy holds the meta
        run = load_run(root, seed_set, meta_dir)
        seed_set = seed_set or (run.grid or {}).get("report_seed_set")
        analysis = Analysis(run)
        perf = read_performance(run.meta_dir / "perf" if run.meta_dir else None)
        tests = run_tests(analysis)
        header = run_header(run, command, analysis.cell_sizes())
        pilot, chosen = pilot_section(root, run, seed_set) if is_benchmark_root(root) else ([], None)
        text = build(analysis, tests, out_dir, header, performance_tables(perf), pilot)
        with atomic_path(out_dir / "results.md") as tmp:
            tmp.write_text(text)
        with atomic_path(out_dir / "results.json") as tmp:
            summary = results_json(analysis, tests)
            if chosen is not None:
                summary["pilot"] = chosen
            tmp.write_text(json.dumps(summary, indent=1) + "\n")
    return text
