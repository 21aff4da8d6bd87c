"""results.md: the sections of a report, from a benchmark root, the copy of its records beside a report, or
a single evaluation (a benchmark of one block). Every number is computed from the records (vla.report.
analysis); this module orders the sections, draws the figures and writes the file."""

from __future__ import annotations

import json
from pathlib import Path

from vla.eval.stats import summarize
from vla.protocol import CENSORED_SHARE
from vla.report.analysis import Analysis, base_success, wall_seconds
from vla.report.blocks import average_interval_kind, blocks_share_states
from vla.report.check_tables import entropy_profile_table, entropy_verdict, near_cap_table
from vla.report.checks import entropy_profiles, near_cap_counts, suite_entropy_profiles
from vla.report.context import (
    cells_table,
    grid_table,
    performance_tables,
    pilot_tables,
    primary_table,
    restated_table,
)
from vla.report.figures import (
    chunk_size_heatmap,
    entropy_profile,
    success_vs_chunk_size,
    success_vs_samples,
    suite_success,
)
from vla.report.hypotheses import Tests, cell_tests, held_out_parts, run_tests, unit_of_inference
from vla.report.notes import (
    RESTATED_NOTE,
    comparison_note,
    near_cap_note,
    primary_note,
    seed_note,
    success_note,
)
from vla.report.paper import paper_section
from vla.report.sources import Run, copy_records, is_benchmark_root, load_run, read_performance
from vla.report.suites import samples_points, suite_rows, suite_table
from vla.report.summary import incomplete_cells, results_json, suite_groups
from vla.report.tables import (
    aac_terms,
    ablation_table,
    comparison_table,
    cost_table,
    equal_compute,
    seed_spread,
    success_table,
    verdict,
)
from vla.utils.io import atomic_path, joined_output_dir

CHECKOUT = Path(__file__).resolve().parents[2]  # paths in grid.json are relative to the checkout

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
SUITE_NOTE = (
    "One policy serves each suite's tasks: success averaged over its tasks (each task and training seed "
    "weighing the same), with a 95% bootstrap interval over the suite's tasks (for `all suites`, over "
    "every suite's tasks, stratified by suite), and its value per seed block beside it, since an interval "
    "over two training seeds would be about the range of their two values; `best_fixed_pilot` is the fixed h the "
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
            f"Registration: `{registration_name(run)}`. "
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
            points = samples_points(a, condition, [t for t in tasks if t in a.tasks(condition)], bool(groups))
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
    fixed = bool(run.grid.get("fixed_caps"))  # the benchmark's own caps: reported, as registering does
    try:
        caps = check_pilot_caps(root, parts, horizons, strict=not fixed)
    except ValueError as err:
        caps = str(err).replace("\n", " ")
    censored = censored_pilots(root, parts, horizons)
    from vla.report.sources import report_parts

    tabled = report_parts(root, parts, seed_set)
    sets = sorted({parts[n].get("seed_set") or "none" for n in tabled})
    where = f"The tables after this section pool the parts {tabled} (seed set {', '.join(sets)})."
    lines = ["## Pilot: what the main run took from it", "", f"{PILOT_NOTE} {where}", ""]
    return [*lines, *pilot_tables(chosen, caps, censored, fixed)], {k: chosen[k] for k in CHOSEN}


def suite_entropy(a: Analysis, groups: dict[str, list[str]]) -> list[str]:
    """Per suite, AAC's entropy profile over every replan of its tasks, before the per-task profiles."""
    profiles = suite_entropy_profiles(a, groups) if groups else []
    if not profiles:
        return []
    head = "Per suite (every replan of the suite's tasks pooled):"
    return [
        head,
        "",
        entropy_verdict(profiles),
        "",
        *entropy_profile_table(profiles, "suite"),
        "Per task:",
        "",
    ]


def primary_section(a: Analysis, tests: Tests) -> list[str]:
    """The registered tests in their unit, restated in the other and per suite, and the regime of their
    cells; nothing for a run without registered tests."""
    if not tests.primary:
        return []
    grid, parts = a.run.grid or {}, (a.run.grid or {}).get("parts") or {}
    sets = sorted({(parts.get(n) or {}).get("seed_set") for n in held_out_parts(a)})
    sizes = {c["pairs"] for r in tests.primary for c in r.cells}
    note = primary_note(
        registration_name(a.run),
        ", ".join(sets),
        len(cell_tests(tests.primary)),
        unit_of_inference(grid),
        grid.get("primary") or [],
        sizes.pop() if len(sizes) == 1 else None,
    )
    lines = ["## Primary tests (registered)", "", note, "", *primary_table(tests.primary)]
    restated = (tests.alternate or []) + (tests.by_suite or [])
    if restated:
        lines += [RESTATED_NOTE, "", *restated_table(restated)]
    return [*lines, "## Cells: the base policy's regime", "", CELLS_NOTE, "", *cells_table(base_success(a))]


def registration_name(run: Run) -> str:
    """The registration grid.json names, and where it is now when it has moved beside the report whose
    records these are, or one folder up (a pilot's report inside its run's: docs/libero/task_given/pilot):
    the copy's grid.json is a record, kept as it was written."""
    named = (run.grid or {}).get("registration")
    if not named or run.meta_dir is None or _still_there(Path(named)):
        return named or "no registration"
    report = run.meta_dir.resolve().parent
    found = [d / Path(named).name for d in (report, report.parent) if (d / Path(named).name).is_file()]
    return f"{named}, since moved to {_checkout_relative(found[0])}" if found else named


def _still_there(named: Path) -> bool:
    """Whether `named` (a checkout-relative path from grid.json) is still there."""
    return (named if named.is_absolute() else CHECKOUT / named).is_file()


def _checkout_relative(path: Path) -> str:
    try:
        return path.resolve().relative_to(CHECKOUT.resolve()).as_posix()
    except ValueError:
        return path.as_posix()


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
    lines += primary_section(a, tests)
    for condition in a.conditions():
        if not a.tasks(condition):
            continue  # only ablation variants ran there
        note = success_note(
            average_interval_kind(a, condition, a.compared_tasks(condition) or a.tasks(condition))
        )
        lines += [f"## Success rate: `{condition}`", "", note, "", *success_table(a, condition)]
    groups = suite_groups(a)
    if groups:
        published = (a.run.grid or {}).get("published") or {}
        note = SUITE_NOTE + (
            f" Published: {published['source']}. {published.get('note', '')}" if published else ""
        )
        lines += ["## Success per suite, beside the published row", "", note.strip(), ""]
        rows = suite_rows(a, groups, published)
        lines += [*suite_table(rows, published, a.horizon), *suite_figures(rows, out_dir / "figures")]
        lines += paper_section(a, groups)
    near = near_cap_table(near_cap_counts(a))
    if near:
        note = near_cap_note(CENSORED_SHARE, bool((a.run.grid or {}).get("fixed_caps")))
        lines += ["## Successes near the cap", "", note, "", *near]
    note = comparison_note([c.stats["interval"] for c in tests.comparisons])
    lines += ["## Paired comparisons: AAC against every other strategy", "", note, ""]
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
        seed_note(blocks_share_states(a)),
        "",
        *seed_spread(a),
    ]
    lines += ["## Which term set AAC's chunk size", "", *aac_terms(a)]
    profiles = entropy_profiles(a)
    if profiles:
        lines += ["## Action entropy along the chunk", "", ENTROPY_NOTE, "", *suite_entropy(a, groups)]
        lines += [entropy_verdict(profiles), "", *entropy_profile_table(profiles)]
        lines += entropy_figures(profiles, out_dir / "figures")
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
