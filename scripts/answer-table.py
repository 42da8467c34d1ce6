#!/usr/bin/env python3
"""The README's answer table: does RBF-DQN need a third of the others' episodes?

Reads each committed study's report/summary.csv (written by `runner report`; this script
computes no statistic, it only picks and formats) and prints one Markdown table: per
condition and task, RBF-DQN's restricted mean episodes to 0.8 and, per comparator, the ratio
of its restricted mean to RBF-DQN's with the report's bootstrap interval. The paper's claim
is a ratio of about 3. A study not yet published, or a task with unfinished runs, says so.
    scripts/answer-table.py [RESULTS_FOLDER]    (default: results/)
    scripts/answer-table.py --write README.md [RESULTS_FOLDER]
With --write, the table replaces the one in that file that starts with the same header line
(and nothing is printed); the file must have it.
"""
import csv
import re
import sys
from pathlib import Path

# (condition, study folder, RBF-DQN variant, comparators); the RBF-DQN variant must be the
# study's report baseline, as the ratios in summary.csv are to it.
CONDITIONS = [
    ("HER for all, 500 episodes (cpu_study)", "cpu_study", "rbf_dqn_her", ["td3_her", "sac_her"]),
    ("HER for all, 1500 episodes (long_her)", "long_her", "rbf_dqn_her", ["td3_her", "sac_her"]),
    ("The paper's upper row: no HER, SB3's learners (upper_row)", "upper_row", "rbf_dqn_epsilon",
     ["sb3_td3", "sb3_sac", "sb3_ppo"]),
    ("The paper's update ratio: RBF-DQN 5 updates per step, TD3/SAC 1 (update_ratio)",
     "update_ratio", "rbf_dqn_her_x5", ["td3_her_x1", "sac_her_x1"]),
]


def rows_of(summary):
    with open(summary, newline="") as f:
        return {(r["task"], r["variant"]): r for r in csv.DictReader(f)}


def num(x, digits=0):
    return f"{float(x):.{digits}f}"


def cell(row, base, planned):
    """The comparator's ratio to the baseline, or why there is none."""
    if row is None or int(row["seeds"]) == 0:
        return "no finished run"
    if int(row["seeds"]) < planned:
        return f"partial ({row['seeds']} of {planned} seeds finished)"
    if int(row["seeds_reached"]) == 0 and int(base["seeds_reached"]) == 0:
        return "neither reached 0.8"
    if not row["restricted_mean_ratio_ci_low"]:
        return "-"
    ratio = num(row["restricted_mean_ratio_to_baseline"], 2)
    low, high = num(row["restricted_mean_ratio_ci_low"], 2), num(row["restricted_mean_ratio_ci_high"], 2)
    text = f"{ratio} [{low}, {high}] ({row['seeds_reached']}/{row['seeds']} reached)"
    # long_her's PLAN.md: with under half of either learner's seeds at 0.8 the restricted mean
    # is mostly the budget, and the ratio is given labelled so.
    if any(2 * int(r["seeds_reached"]) < int(r["seeds"]) for r in (row, base)):
        text += ", not measured: under half the seeds of one of the two reached 0.8"
    return text


HEADER = ("| condition | task | RBF-DQN: restricted mean episodes to 0.8 [95%] (reached) | "
          "others' restricted mean over RBF-DQN's [95%] (paper: about 3) |")


def write_into(path, table):
    """Replaces the table in `path` that starts with HEADER by `table` (a list of lines)."""
    lines = Path(path).read_text().split("\n")
    if HEADER not in lines:
        sys.exit(f"answer-table: {path} has no answer table (its header line) to replace")
    start = lines.index(HEADER)
    end = start
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    lines[start:end] = table
    tmp = Path(str(path) + ".tmp")
    tmp.write_text("\n".join(lines))
    tmp.replace(path)


def main():
    args = sys.argv[1:]
    target = None
    if args[:1] == ["--write"]:
        if len(args) < 2:
            sys.exit("answer-table: --write needs the file whose table it replaces")
        target, args = args[1], args[2:]
    results = Path(args[0] if args else "results")
    table = []
    table_rows(results, table.append)
    if target:
        write_into(target, table)
    else:
        for line in table:
            sys.stdout.write(line + "\n")


def table_rows(results, out):
    out(HEADER)
    out("|---|---|---|---|")
    for label, study, base_variant, others in CONDITIONS:
        summary = results / study / "report" / "summary.csv"
        if not summary.exists():
            out(f"| {label} | - | not run yet | - |")
            continue
        sweep = (results / study / "sweep.yaml").read_text()
        named = re.search(r"^report:.*\bbaseline: *([A-Za-z0-9_.-]+)", sweep, re.M)
        if not named or named.group(1) != base_variant:
            sys.exit(f"answer-table: {study}'s report baseline is "
                     f"{named.group(1) if named else 'not set'}, not {base_variant}: "
                     "its ratios would not be to RBF-DQN")
        seeds = re.search(r"^seeds: *(\d+|\[[^]]*\])", sweep, re.M)
        if not seeds:
            sys.exit(f"answer-table: {study}/sweep.yaml has no top-level seeds")
        given = seeds.group(1)
        planned = len(given.strip("[]").split(",")) if given.startswith("[") else int(given)
        rows = rows_of(summary)
        tasks = list(dict.fromkeys(t for t, _ in rows))
        for task in tasks:
            base = rows.get((task, base_variant))
            if base is None or int(base["seeds"]) == 0:
                out(f"| {label} | {task} | no finished run | - |")
                continue
            tau = num(base["restricted_mean_tau"])
            text = (f"{num(base['restricted_mean_to_threshold'])} "
                    f"[{num(base['restricted_mean_ci_low'])}, {num(base['restricted_mean_ci_high'])}] "
                    f"of {tau} ({base['seeds_reached']}/{base['seeds']})")
            if int(base["seeds"]) < planned:
                text += f", partial ({base['seeds']} of {planned} seeds finished)"
            ratios = "; ".join(f"{v} {cell(rows.get((task, v)), base, planned)}" for v in others)
            out(f"| {label} | {task} | {text} | {ratios} |")


if __name__ == "__main__":
    main()
