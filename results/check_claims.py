#!/usr/bin/env python3
"""Recomputes, from the committed run files alone, every number the README's "Results"
section and results/*/README.md take from the studies' data.

    python3 results/check_claims.py results > results/check_claims.txt

Python 3 standard library only. Reads, per study folder results/<study>/: sweep.yaml (the
`report:` section: threshold, window, baseline; the runner's defaults 0.8, 5 and the first
variant where it sets none) and, per run folder <task>/<variant>/seed<k>/, run.yaml (eval
episodes), eval.csv (success_rate), train.csv (success, mean_loss) and status.json
(wall_seconds; train.csv's last wall_seconds where a folder has no status.json). Nothing under
report/ is read.

Definitions (those of src/experiment/report.rs and stats.rs, but exact):
- an evaluation's success count is round(success_rate x n), n = run.yaml's eval episodes;
- a seed's smoothed curve is the trailing mean over `window` evaluations (fewer at the
  start), kept as a fraction of integers;
- episodes to threshold: the first evaluation episode where the smoothed curve reaches the
  threshold, i.e. summed counts >= threshold x summed episodes, decided exactly; a seed that
  never reaches it counts at its last evaluated episode (">=");
- final success: the mean of a seed's last `window` evaluations; across seeds, mean and 95%
  Student-t interval (t quantiles of stats.rs), printed clipped to [0, 1] (episodes: to >= 0);
- ratio: a variant's mean episodes to threshold over the baseline's, where every seed of both
  reached it;
- largest fall: max over evaluations of (running peak of the smoothed curve - smoothed value);
  a seed "collapsed" when it exceeds 1/2;
- IQM and probability of improvement: point estimates only (rliable's definitions as the
  report's: IQM = mean after dropping floor(n/4) runs at each end of all runs pooled; P(X > Y) =
  per task Mann-Whitney U / (n_x n_y), ties half, averaged over tasks). Their bootstrap
  intervals are not recomputed here (they need the runner's resampling generator);
- TD loss: train.csv mean_loss averaged over blocks of 50 episodes (1-50, 51-100, ...), blocks
  before episode 200 skipped, as results/sensitivity/collapse_table.py;
- byte-identical: train.csv and eval.csv rows equal except their last column (wall seconds);
- Fisher's exact test: two-sided, the sum of the probabilities of every table with the same
  margins no more likely than the observed one (scipy's rule), computed in fractions.
"""
import csv
import json
import math
import os
import sys
from fractions import Fraction as F

T975 = [12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281,
        2.2010, 2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860,
        2.0796, 2.0739, 2.0687, 2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423]
BLOCK, SKIP_BLOCKS = 50, 4


# ---------------------------------------------------------------- reading the committed files

def flow_map(text):
    """{a: 1, b: x} -> dict of strings (flat flow mappings only)."""
    text = text.strip()
    assert text.startswith("{") and text.endswith("}"), text
    out = {}
    for part in text[1:-1].split(","):
        if part.strip():
            k, v = part.split(":", 1)
            out[k.strip()] = v.strip()
    return out


def yaml_section(path, key):
    """The top-level mapping `key:` of a YAML file, flow or block style, as strings."""
    lines = open(path).read().splitlines()
    for i, line in enumerate(lines):
        if line.startswith(key + ":"):
            rest = line[len(key) + 1:].split("#")[0].strip()
            if rest:
                return flow_map(rest)
            out = {}
            for sub in lines[i + 1:]:
                if not sub.startswith(" "):
                    break
                if ":" in sub and sub.startswith("  ") and not sub.startswith("   "):
                    k, v = sub.strip().split(":", 1)
                    out[k.strip()] = v.split("#")[0].strip()
            return out
    return None


def first_variant(path):
    """The first key under `variants:` (the runner's default baseline), if it has no grid."""
    lines = open(path).read().splitlines()
    start = lines.index("variants:")
    name = None
    for sub in lines[start + 1:]:
        if sub.startswith("  ") and not sub.startswith("   ") and sub.strip().endswith(":"):
            if name is not None:
                break
            name = sub.strip()[:-1]
        elif name is not None and sub.strip().startswith("grid:"):
            return None
        elif not sub.startswith(" ") and sub.strip():
            break
    return name


class Study:
    def __init__(self, root):
        self.root = root
        self.name = os.path.basename(root.rstrip("/"))
        sweep = os.path.join(root, "sweep.yaml")
        rep = yaml_section(sweep, "report") or {}
        self.threshold = F(rep.get("threshold", "0.8"))
        self.window = int(rep.get("window", "5"))
        self.baseline = rep.get("baseline") or first_variant(sweep)
        ev = yaml_section(sweep, "eval") or {}
        self.eval_episodes = int(ev.get("episodes", "10"))
        line = next((l for l in open(sweep) if l.startswith("tasks:")), "tasks: []")
        self.task_order = [t.strip() for t in line.split(":", 1)[1].strip().strip("[]").split(",") if t.strip()]
        self.runs = {}
        for task in sorted(os.listdir(root)):
            tdir = os.path.join(root, task)
            if not os.path.isdir(tdir) or task in ("report", "sb3"):
                continue
            for variant in sorted(os.listdir(tdir)):
                vdir = os.path.join(tdir, variant)
                if not os.path.isdir(vdir):
                    continue
                for seed in sorted(os.listdir(vdir)):
                    d = os.path.join(vdir, seed)
                    if os.path.exists(os.path.join(d, "eval.csv")):
                        self.runs[(task, variant, int(seed[4:]))] = Run(self, d)

    def tasks(self):
        have = {k[0] for k in self.runs}
        return [t for t in self.task_order if t in have] + sorted(have - set(self.task_order))

    def variants(self, task=None):
        return sorted({k[1] for k in self.runs if task is None or k[0] == task})

    def seeds(self, task, variant):
        return [self.runs[k] for k in sorted(self.runs) if k[0] == task and k[1] == variant]


class Run:
    def __init__(self, study, d):
        self.dir = d
        self.window = study.window
        self.threshold = study.threshold
        n = study.eval_episodes
        ry = os.path.join(d, "run.yaml")
        if os.path.exists(ry):
            n = int(yaml_section(ry, "eval")["episodes"])
        self.n = n
        self.eval_rows = list(csv.reader(open(os.path.join(d, "eval.csv"))))
        self.train_rows = list(csv.reader(open(os.path.join(d, "train.csv"))))
        eh, th = self.eval_rows[0], self.train_rows[0]
        ei, si = eh.index("episode"), eh.index("success_rate")
        self.episodes, self.counts = [], []
        for r in self.eval_rows[1:]:
            x = float(r[si]) * n
            c = round(x)
            assert abs(x - c) < 1e-6, (d, r)
            self.episodes.append(int(r[ei]))
            self.counts.append(c)
        col = {c: i for i, c in enumerate(th)}
        self.train = [(int(r[col["episode"]]), int(r[col["success"]]), r[col["mean_loss"]])
                      for r in self.train_rows[1:]]
        # A run's wall time: status.json's wall_seconds (the whole run, final checkpoint
        # included) where the folder has one, else train.csv's last wall_seconds (which the
        # report's "wall h" column uses; up to 1.4 s less).
        sj = os.path.join(d, "status.json")
        if os.path.exists(sj):
            self.wall = float(json.load(open(sj))["wall_seconds"])
        else:
            self.wall = float(self.train_rows[-1][col["wall_seconds"]])
        self.episodes_done = int(self.train_rows[-1][col["episode"]])
        w = self.window
        self.smooth = []
        for i in range(len(self.counts)):
            part = self.counts[max(0, i - w + 1):i + 1]
            self.smooth.append(F(sum(part), n * len(part)))

    def first_reach(self, level=None):
        level = self.threshold if level is None else F(level)
        for e, s in zip(self.episodes, self.smooth):
            if s >= level:
                return e, True
        return self.episodes[-1], False

    def final(self):
        part = self.counts[-self.window:]
        return F(sum(part), self.n * len(part))

    def fall(self):
        """(largest fall, peak, peak episode, episode of the low, last episode before the low
        where the smoothed curve stood within 0.05 of that peak)."""
        peak, peak_at, best = None, None, (F(0), None, None, None)
        for e, s in zip(self.episodes, self.smooth):
            if peak is None or s > peak:
                peak, peak_at = s, e
            if peak - s > best[0]:
                best = (peak - s, peak, peak_at, e)
        fall, peak, peak_at, low_at = best
        within = None
        if low_at is not None:
            for e, s in zip(self.episodes, self.smooth):
                if e > low_at:
                    break
                if s >= peak - F(1, 20):
                    within = e
        return fall, peak, peak_at, low_at, within

    def loss_blocks(self):
        blocks = {}
        for e, _, loss in self.train:
            try:
                x = float(loss)
            except ValueError:
                continue
            if math.isfinite(x):
                blocks.setdefault((e - 1) // BLOCK, []).append(x)
        return {b: sum(v) / len(v) for b, v in blocks.items() if b >= SKIP_BLOCKS}

    def loss_turn(self):
        """(end episode of the lowest 50-episode block, largest later block / lowest)."""
        m = self.loss_blocks()
        if not m:
            return None, None
        low = min(m, key=m.get)
        return (low + 1) * BLOCK, max(m[b] for b in m if b >= low) / m[low]

    def between(self, a, b):
        vals = [s for e, s in zip(self.episodes, self.smooth) if a <= e <= b]
        return min(vals), max(vals)

    def at(self, episode):
        return self.smooth[self.episodes.index(episode)]

    def first_train_success(self):
        for e, s, _ in self.train:
            if s:
                return e
        return None

    def rows_without_wall(self, rows):
        return [r[:-1] for r in rows]


# ---------------------------------------------------------------- statistics

def mean_ci(xs):
    xs = [F(x) for x in xs]
    n = len(xs)
    mean = sum(xs) / n
    if n < 2:
        return float(mean), None, None
    var = sum((x - mean) ** 2 for x in xs) / (n - 1)
    half = T975[n - 2] * math.sqrt(var / n)
    return float(mean), float(mean) - half, float(mean) + half


def fmt_ci(xs, digits=2, hi_clip=1.0):
    m, lo, hi = mean_ci(xs)
    if lo is None:
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} [{max(lo, 0.0):.{digits}f}, {min(hi, hi_clip):.{digits}f}]"


def f2(x):
    return f"{float(x):.2f}"


def iqm(xs):
    xs = sorted(F(x) for x in xs)
    k = len(xs) // 4
    mid = xs[k:len(xs) - k]
    return sum(mid) / len(mid)


def improvement(study, x, y):
    """P(a run of x ends above a run of y): Mann-Whitney per task, averaged over tasks."""
    vals = []
    for t in study.tasks():
        a = [r.final() for r in study.seeds(t, x)]
        b = [r.final() for r in study.seeds(t, y)]
        if a and b:
            u = sum(F(1) if p > q else F(1, 2) if p == q else F(0) for p in a for q in b)
            vals.append(u / (len(a) * len(b)))
    return sum(vals) / len(vals)


def mw_task(study, task, x, y):
    a = [r.final() for r in study.seeds(task, x)]
    b = [r.final() for r in study.seeds(task, y)]
    u = sum(F(1) if p > q else F(1, 2) if p == q else F(0) for p in a for q in b)
    return u / (len(a) * len(b))


def fisher(a, b, c, d):
    """Two-sided Fisher's exact p for [[a, b], [c, d]]."""
    r1, c1, n = a + b, a + c, a + b + c + d

    def p(x):
        return F(math.comb(c1, x) * math.comb(n - c1, r1 - x), math.comb(n, r1))
    obs = p(a)
    lo, hi = max(0, r1 + c1 - n), min(r1, c1)
    return float(sum(p(x) for x in range(lo, hi + 1) if p(x) <= obs))


def identical_until(r1, r2):
    """Last training episode up to which two runs' train.csv rows (minus wall seconds) agree, and
    whether their whole train.csv and eval.csv agree."""
    t1, t2 = r1.rows_without_wall(r1.train_rows[1:]), r2.rows_without_wall(r2.train_rows[1:])
    last = 0
    for a, b in zip(t1, t2):
        if a != b:
            break
        last = int(a[0])
    whole = t1 == t2 and r1.rows_without_wall(r1.eval_rows) == r2.rows_without_wall(r2.eval_rows)
    return last, whole


def rng(xs, digits=0):
    return f"{min(xs):.{digits}f}-{max(xs):.{digits}f}"


# ---------------------------------------------------------------- per study output

def summary_table(st):
    print(f"threshold {st.threshold} (exact), window {st.window}, baseline {st.baseline}, "
          f"{len(st.runs)} runs")
    print("task | variant | final success (per seed) | episodes to threshold | reached | ratio | "
          "largest fall per seed (worst) | wall s per run")
    for t in st.tasks():
        base = st.seeds(t, st.baseline) if st.baseline else []
        base_all = base and all(r.first_reach()[1] for r in base)
        for v in st.variants(t):
            rs = st.seeds(t, v)
            finals = [r.final() for r in rs]
            reach = [r.first_reach() for r in rs]
            n_reached = sum(1 for _, ok in reach if ok)
            eps = [e for e, _ in reach]
            cens = ">= " if n_reached < len(rs) else ""
            ratio = "-"
            if base_all and n_reached == len(rs):
                ratio = f"{float(F(sum(eps), len(eps)) / F(sum(r.first_reach()[0] for r in base), len(base))):.2f}"
            falls = [r.fall()[0] for r in rs]
            print(f"{t} | {v} | {fmt_ci(finals)} ({', '.join(f2(x) for x in finals)}) | "
                  f"{cens}{fmt_ci(eps, 0, float('inf'))} ({', '.join(str(e) for e in eps)}) | "
                  f"{n_reached}/{len(rs)} | {ratio} | {', '.join(f2(x) for x in falls)} "
                  f"({f2(max(falls))}) | {rng([r.wall for r in rs])}")
    print()


def aggregates(st, baseline):
    print("Over all tasks (points only; intervals: the report's bootstrap, not recomputed):")
    for v in st.variants():
        finals = [r.final() for k, r in st.runs.items() if k[1] == v]
        line = f"  {v}: IQM of final success {f2(iqm(finals))} ({len(finals)} runs)"
        if v != baseline:
            line += f"; P({v} > {baseline}) {f2(improvement(st, v, baseline))}"
        print(line)
    print()


def wall_hours(st):
    print("Run-hours (sum of the runs' wall seconds):")
    total = sum(r.wall for r in st.runs.values())
    print(f"  all {len(st.runs)} runs: {total / 3600:.2f} h ({total / 60:.1f} min); per run {rng([r.wall for r in st.runs.values()])} s")
    for t in st.tasks():
        rs = [r for k, r in st.runs.items() if k[0] == t]
        print(f"  {t}: {sum(r.wall for r in rs) / 3600:.2f} h over {len(rs)} runs, "
              f"{rng([r.wall for r in rs])} s a run")
    print()


def cpu_study(st):
    print("== cpu_study ==")
    summary_table(st)
    aggregates(st, "rbf_dqn_her")
    wall_hours(st)
    print("Wall seconds per run on push_button, by learner:")
    for v in st.variants("push_button"):
        print(f"  {v}: {rng([r.wall for r in st.seeds('push_button', v)])}")
    rbf = st.seeds("push_button", "rbf_dqn_her") + st.seeds("push_button", "rbf_dqn_her_epsilon")
    print(f"  RBF-DQN (both variants): {rng([r.wall for r in rbf])}")
    print()
    print("Push Button: first training episode with success, per seed (train.csv):")
    firsts = []
    for v in ("rbf_dqn_her", "rbf_dqn_her_epsilon", "td3_her", "sac_her", "ppo"):
        fs = [r.first_train_success() for r in st.seeds("push_button", v)]
        tot = [sum(s for _, s, _ in r.train) for r in st.seeds("push_button", v)]
        print(f"  {v}: {fs} (successful training episodes per seed: {tot})")
        if v != "ppo":
            firsts += fs
    got = [f for f in firsts if f is not None]
    print(f"  off-policy seeds: {len(firsts)}, with none: {firsts.count(None)}, "
          f"first successes at {min(got)}-{max(got)}")
    print()
    print(f"Reach Target, P(td3_her > rbf_dqn_her) within the task (3 x 3 runs): "
          f"{f2(mw_task(st, 'reach_target', 'td3_her', 'rbf_dqn_her'))}")
    for v in ("td3_her", "sac_her"):
        print(f"Open Drawer, P(rbf_dqn_her_epsilon > {v}) within the task: "
              f"{f2(mw_task(st, 'open_drawer', 'rbf_dqn_her_epsilon', v))}")
    print()
    print("Largest falls: worst seed per variant over all tasks, and where:")
    for v in st.variants():
        rows = sorted(((r.fall()[0], k) for k, r in st.runs.items() if k[1] == v), reverse=True)
        print(f"  {v}: " + "; ".join(f"{f2(f)} {k[0]} seed {k[2]}" for f, k in rows[:3]))
    r = st.runs[("toilet_seat_down", "rbf_dqn_her_epsilon", 2)]
    fall, peak, peak_at, low_at, _ = r.fall()
    print(f"  toilet_seat_down rbf_dqn_her_epsilon seed 2: peak {f2(peak)} at {peak_at}, "
          f"low {f2(peak - fall)} at {low_at}, smoothed at 500 {f2(r.at(500))}")
    print()


def cpu_ablation(st):
    print("== cpu_ablation ==")
    summary_table(st)
    aggregates(st, "rbf_dqn")
    wall_hours(st)
    last4 = [r for k, r in st.runs.items() if k[0] != "reach_target"]
    print(f"Wall seconds a run on the four tasks after Reach Target: {rng([r.wall for r in last4])}")
    for v in st.variants("push_button"):
        print(f"  push_button {v}: {rng([r.wall for r in st.seeds('push_button', v)])}")
    others = [r for v in ("rbf_dqn_her", "rbf_dqn_per", "rbf_dqn_her_per")
              for r in st.seeds("push_button", v)]
    print(f"  push_button, the variants other than the plain buffer: {rng([r.wall for r in others])}")
    spread = max((max(r.wall for r in st.seeds(t, v)) / min(r.wall for r in st.seeds(t, v)), t, v)
                 for t in st.tasks() for v in st.variants(t))
    print(f"  largest ratio of the slowest to the fastest seed of one task and variant: "
          f"{spread[0]:.2f} ({spread[1]} {spread[2]})")
    rt = [r.wall for r in st.runs.values() if r.dir.split(os.sep)[-3] == "reach_target"]
    print(f"  reach_target slowest over fastest run (any variant): {max(rt) / min(rt):.2f}")
    print()
    her = [r.final() for t in ("reach_target", "pick_and_lift")
           for v in ("rbf_dqn_her", "rbf_dqn_her_per") for r in st.seeds(t, v)]
    noher = [r.final() for t in ("reach_target", "pick_and_lift")
             for v in ("rbf_dqn", "rbf_dqn_per") for r in st.seeds(t, v)]
    print(f"Reach Target and Pick and Lift: final success of HER seeds {f2(min(her))}-{f2(max(her))}, "
          f"without HER at most {f2(max(noher))}")
    for t in ("reach_target", "pick_and_lift"):
        h = [r.final() for v in ("rbf_dqn_her", "rbf_dqn_her_per") for r in st.seeds(t, v)]
        nh = [r.final() for v in ("rbf_dqn", "rbf_dqn_per") for r in st.seeds(t, v)]
        print(f"  {t}: every HER seed above every seed without: {min(h) > max(nh)}")
    rt = [max(r.counts) / r.n for v in ("rbf_dqn", "rbf_dqn_per") for r in st.seeds("reach_target", v)]
    rts = [max(r.smooth) for v in ("rbf_dqn", "rbf_dqn_per") for r in st.seeds("reach_target", v)]
    print(f"  reach_target plain and PER: highest single evaluation {max(rt):.2f}, "
          f"highest smoothed {f2(max(rts))}")
    print("Per seed final success:")
    for t, v in (("push_button", "rbf_dqn_her"), ("toilet_seat_down", "rbf_dqn_per"),
                 ("open_drawer", "rbf_dqn"), ("open_drawer", "rbf_dqn_per")):
        print(f"  {t} {v}: {', '.join(f2(r.final()) for r in st.seeds(t, v))}")
    spreads = {v: max(r.final() for r in st.seeds("toilet_seat_down", v)) -
               min(r.final() for r in st.seeds("toilet_seat_down", v)) for v in st.variants()}
    print(f"  toilet_seat_down spread of seed finals: " +
          ", ".join(f"{v} {f2(s)}" for v, s in spreads.items()))
    tsd = [r for r in st.seeds("toilet_seat_down", "rbf_dqn_per")]
    print(f"  toilet_seat_down rbf_dqn_per seeds reaching 0.8: {sum(r.first_reach()[1] for r in tsd)}")
    print("Largest falls:")
    for v in st.variants():
        fs = [(r.fall()[0], k) for k, r in st.runs.items() if k[1] == v]
        f, k = max(fs)
        print(f"  {v}: worst {f2(f)} ({k[0]} seed {k[2]})")
    for t in ("reach_target", "push_button", "open_drawer"):
        fs = [r.fall()[0] for r in st.seeds(t, "rbf_dqn_her_per")]
        print(f"  rbf_dqn_her_per {t}: worst {f2(max(fs))}")
    od = [max(r.counts) / r.n for r in st.seeds("open_drawer", "rbf_dqn_her_per")]
    print(f"  rbf_dqn_her_per open_drawer: highest single evaluation {max(od):.2f}")
    print("Push Button evaluations (raw success, episode:value where not 0):")
    for v, s in (("rbf_dqn", 0), ("rbf_dqn_her_per", 2)):
        r = st.runs[("push_button", v, s)]
        nz = [f"{e}:{c / r.n:.1f}" for e, c in zip(r.episodes, r.counts) if c]
        zeros_from = next(e for i, e in enumerate(r.episodes) if all(c == 0 for c in r.counts[i:]))
        print(f"  {v} seed {s}: {' '.join(nz)}; 0 from episode {zeros_from} on")
        span = [c for e, c in zip(r.episodes, r.counts) if 200 <= e <= 440]
        if v == "rbf_dqn":
            print(f"    episodes 200-440: {len(span)} evaluations, {sum(1 for c in span if c)} above 0, "
                  f"range {min(span) / r.n:.1f}-{max(span) / r.n:.1f}")
    print("P(rbf_dqn_her_per > rbf_dqn) per task (exact ties count half):",
          ", ".join(f"{t} {mw_task(st, t, 'rbf_dqn_her_per', 'rbf_dqn')}" for t in st.tasks()))
    a = [r.final() for r in st.seeds("toilet_seat_down", "rbf_dqn_her_per")]
    b = [r.final() for r in st.seeds("toilet_seat_down", "rbf_dqn")]
    print(f"  toilet_seat_down finals: rbf_dqn_her_per {[str(x) for x in a]}, rbf_dqn {[str(x) for x in b]}"
          " (seed 2 of each ends at exactly 2/5: a tie)")
    print("Toilet Seat Down, plain RBF-DQN: successful training episodes among the first 100:",
          [sum(s for e, s, _ in r.train if e <= 100) for r in st.seeds("toilet_seat_down", "rbf_dqn")])
    print()


def sensitivity(st, long_tau, long_lr):
    print("== sensitivity ==")
    summary_table(st)
    wall_hours(st)
    print("P(variant > base), points:")
    for v in st.variants():
        if v != "base":
            print(f"  {v}: {f2(improvement(st, v, 'base'))}")
    print()
    base = {r_seed: st.runs[("reach_target", "base", r_seed)] for r_seed in range(3)}
    print("Byte identity with base (train.csv and eval.csv without wall seconds):")
    dup = set()
    for v in ("clip__max_grad_norm_1", "clip__max_grad_norm_10"):
        for s in range(3):
            r = st.runs[("reach_target", v, s)]
            last, whole = identical_until(r, base[s])
            fall, peak, peak_at, low_at, within = r.fall()
            print(f"  {v} seed {s}: identical through episode {last} (whole logs identical: {whole}); "
                  f"its fall {f2(fall)}: peak {f2(peak)} at {peak_at}, last within 0.05 of it at {within}, "
                  f"low at {low_at}")
            if whole or (within is not None and last >= within):
                dup.add((v, s))
    print(f"  counted as duplicates of base: {sorted(dup)}")
    print()
    print("Collapses (largest fall > 0.5) and the TD loss: lowest block end, growth, and lead = "
          "(last evaluation within 0.05 of the peak) - (lowest block end):")
    collapses = []
    for label, study in (("sensitivity", st), ("sensitivity_long", long_tau), ("sensitivity_long_lr", long_lr)):
        for k, r in sorted(study.runs.items()):
            fall, peak, peak_at, low_at, within = r.fall()
            if fall > F(1, 2):
                end, grew = r.loss_turn()
                d = (k[1], k[2]) in dup and label == "sensitivity"
                collapses.append((label, k, end, grew, within, d))
                print(f"  {label} {k[1]} seed {k[2]}: fall {f2(fall)} (peak {f2(peak)} at {peak_at}, "
                      f"within 0.05 until {within}, low {f2(peak - fall)} at {low_at}); loss lowest block "
                      f"ends {end}, grew x{grew:.1f}; lead {within - end}"
                      + ("; DUPLICATE of base" if d else ""))
    first = [c for c in collapses if c[0] != "sensitivity_long_lr" and not c[5]]
    leads = [c[4] - c[2] for c in first]
    print(f"  distinct collapses in sensitivity and sensitivity_long: {len(first)}; the loss's lowest "
          f"block ended before the success left its peak in {sum(1 for x in leads if x > 0)}, "
          f"leads {sorted(x for x in leads if x > 0)}, within one 50-episode block (<= 50): "
          f"{sum(1 for x in leads if 0 < x <= 50)}; otherwise {[x for x in leads if x <= 0]}")
    print()
    coll = lambda r: r.fall()[0] > F(1, 2)
    grew_ok = [(k, r.loss_turn()) for k, r in st.runs.items() if coll(r)]
    print("Collapsed runs in sensitivity: loss lowest-block ends "
          f"{rng([g[1][0] for g in grew_ok])}, growth x{min(g[1][1] for g in grew_ok):.1f}-"
          f"x{max(g[1][1] for g in grew_ok):.1f}")
    nc = [r.loss_turn()[1] for r in st.runs.values() if r.first_reach()[1] and not coll(r)]
    print(f"Runs that reached 0.8 and did not collapse: growth x{min(nc):.1f}-x{max(nc):.1f} ({len(nc)} runs)")
    slow = ("tau__tau_0.001", "lr__lr_1e-4__lr_location_1e-5", "lr__lr_1e-4__lr_location_3e-6",
            "lr__lr_3e-5__lr_location_1e-5", "lr__lr_3e-5__lr_location_3e-6", "beta__beta_0.3")
    fs = [r.fall()[0] for v in slow for r in st.seeds("reach_target", v)]
    print(f"tau 0.001, the four lr settings and beta 0.3: {len(fs)} seeds, collapsed "
          f"{sum(1 for f in fs if f > F(1, 2))}, largest falls {f2(min(fs))}-{f2(max(fs))}")
    e3 = [F(sum(r.first_reach()[0] for r in st.seeds("reach_target", v)), 3)
          for v in ("tau__tau_0.001", "lr__lr_1e-4__lr_location_1e-5", "lr__lr_1e-4__lr_location_3e-6")]
    b = F(sum(r.first_reach()[0] for r in st.seeds("reach_target", "base")), 3)
    print(f"The three stable learners' mean episodes to 0.8: {', '.join(f'{float(x):.0f}' for x in e3)}; "
          f"base {float(b):.0f}; ratios {', '.join(f'{float(x / b):.2f}' for x in e3)}")
    print()
    group_slow = ("tau__tau_0.001", "lr__lr_1e-4__lr_location_1e-5", "lr__lr_1e-4__lr_location_3e-6",
                  "beta__beta_0.3")
    group_fast = ("base", "goal_copy", "huber__loss_huber", "clip__max_grad_norm_1", "tau__tau_0.02")

    def count(group, skip=()):
        rs = [(v, r) for v in group for r in st.seeds("reach_target", v)
              if r.first_reach()[1] and (v, int(r.dir[-1])) not in skip]
        return len(rs), sum(1 for _, r in rs if coll(r))
    ns, cs = count(group_slow)
    nf, cf = count(group_fast)
    print(f"Fisher, seeds that reached 0.8: slow {cs}/{ns} collapsed, fast {cf}/{nf}: p = "
          f"{fisher(cs, ns - cs, cf, nf - cf):.4f}")
    nf2, cf2 = count(group_fast, dup)
    print(f"  without the duplicates of base ({len(dup)} max_grad_norm seeds): fast {cf2}/{nf2}: p = "
          f"{fisher(cs, ns - cs, cf2, nf2 - cf2):.4f}")
    allmg = {("clip__max_grad_norm_1", s) for s in range(3)}
    nf3, cf3 = count(group_fast, allmg)
    print(f"  without all of max_grad_norm 1: fast {cf3}/{nf3}: p = {fisher(cs, ns - cs, cf3, nf3 - cf3):.4f}")
    print(f"Fisher, 0 of 3 against 2 of 3: p = {fisher(0, 3, 2, 1):.2f}")
    print()
    print("First episode at a smoothed 1.0, per seed:")
    for v in ("base", "tau__tau_0.001"):
        print(f"  {v}: {[r.first_reach(1)[0] if r.first_reach(1)[1] else None for r in st.seeds('reach_target', v)]}")
    for label, study in (("sensitivity", st), ("sensitivity_long", long_tau)):
        for k, r in sorted(study.runs.items()):
            fall, peak, peak_at, low_at, within = r.fall()
            if fall > F(1, 2) and not (label == "sensitivity" and (k[1], k[2]) in dup):
                e1, ok = r.first_reach(1)
                print(f"  collapse {label} {k[1]} seed {k[2]}: first 1.0 at {e1 if ok else None}, "
                      f"within 0.05 of the peak until {within}: "
                      f"{(within - e1) if ok else '-'} episodes after its first 1.0")
    r0 = base[0]
    print(f"base seed 0: smoothed {f2(r0.at(880))} at 880; seed 2 {f2(base[2].at(1000))} at 1000")
    b3 = st.seeds("reach_target", "beta__beta_3")
    print(f"beta 3: highest smoothed per seed {[f2(max(r.smooth)) for r in b3]}")
    print()


def long_tau(st):
    print("== sensitivity_long ==")
    summary_table(st)
    wall_hours(st)
    for r in st.seeds("reach_target", "tau__tau_0.001"):
        s = int(r.dir[-1])
        e1 = r.first_reach(1)[0]
        print(f"  seed {s}: first smoothed 1.0 at {e1}")
        for a, b in {0: ((580, 1620), (1700, 1700), (1720, 2000)), 1: ((600, 1740), (1760, 2000)),
                     2: ((680, 2000),)}[s]:
            lo, hi = r.between(a, b)
            print(f"    smoothed over {a}-{b}: {f2(lo)}-{f2(hi)}")
        print(f"    at 2000 {f2(r.at(2000))}; final {f2(r.final())}; loss {r.loss_turn()}")
    print()


def long_lr(st):
    print("== sensitivity_long_lr ==")
    summary_table(st)
    wall_hours(st)
    print(f"P(lr_location 1e-5 > 3e-6): "
          f"{f2(improvement(st, 'lr__lr_1e-4__lr_location_1e-5', 'lr__lr_1e-4__lr_location_3e-6'))}")
    for v in ("lr__lr_1e-4__lr_location_3e-6", "lr__lr_1e-4__lr_location_1e-5"):
        for r in st.seeds("reach_target", v):
            s = int(r.dir[-1])
            e1 = r.first_reach(1)[0] if r.first_reach(1)[1] else None
            lo, hi = r.between(1000, 2000)
            fall, peak, peak_at, low_at, within = r.fall()
            print(f"  {v} seed {s}: first smoothed 1.0 at {e1}; over 1000-2000 {f2(lo)}-{f2(hi)}; "
                  f"final {f2(r.final())}; fall {f2(fall)} (peak {f2(peak)} at {peak_at}, within 0.05 "
                  f"until {within}, low at {low_at}); loss {r.loss_turn()}")
    r = st.runs[("reach_target", "lr__lr_1e-4__lr_location_1e-5", 0)]
    print(f"  1e-5 seed 0: smoothed at 1220 {f2(r.at(1220))}; over 1700-2000 {'-'.join(f2(x) for x in r.between(1700, 2000))}; "
          f"first 1.0 after 1220 at {next(e for e, x in zip(r.episodes, r.smooth) if e > 1220 and x == 1)}")
    last_not1 = max(e for e, x in zip(r.episodes, r.smooth) if x != 1)
    print(f"  1e-5 seed 0: smoothed 1.00 at every evaluation after episode {last_not1}")
    r = st.runs[("reach_target", "lr__lr_1e-4__lr_location_1e-5", 1)]
    print(f"  1e-5 seed 1: over 880-1500 {'-'.join(f2(x) for x in r.between(880, 1500))}; at 1640 {f2(r.at(1640))}; "
          f"first 0.00 at {next(e for e, x in zip(r.episodes, r.smooth) if x == 0 and e > 1000)}")
    r = st.runs[("reach_target", "lr__lr_1e-4__lr_location_1e-5", 2)]
    print(f"  1e-5 seed 2: at 900 {f2(r.at(900))}, at 1240 {f2(r.at(1240))}; first 1.0 after 1240 at "
          f"{next(e for e, x in zip(r.episodes, r.smooth) if e > 1240 and x == 1)}")
    print()


def quickstart(st):
    print("== quickstart ==")
    summary_table(st)
    wall_hours(st)


def precision(st):
    print("== precision ==")
    summary_table(st)
    wall_hours(st)


def long_her(st):
    print("== long_her (issue 34, study 1) ==")
    summary_table(st)
    wall_hours(st)


def parity(st):
    print("== parity (ours against SB3's own learners, issue 30) ==")
    summary_table(st)
    wall_hours(st)


def compare_sb3(st):
    print("== compare_sb3 (ours) ==")
    summary_table(st)


def main(results):
    st = {name: Study(os.path.join(results, name)) for name in
          ("cpu_study", "cpu_ablation", "sensitivity", "sensitivity_long", "sensitivity_long_lr",
           "quickstart", "precision", "long_her", "parity")}
    cpu_study(st["cpu_study"])
    cpu_ablation(st["cpu_ablation"])
    sensitivity(st["sensitivity"], st["sensitivity_long"], st["sensitivity_long_lr"])
    long_tau(st["sensitivity_long"])
    long_lr(st["sensitivity_long_lr"])
    quickstart(st["quickstart"])
    precision(st["precision"])
    long_her(st["long_her"])
    parity(st["parity"])
    ours = Study.__new__(Study)
    ours.__init__(os.path.join(results, "compare_sb3"))
    ours.runs = {}
    base = os.path.join(results, "compare_sb3", "ours")
    for v in sorted(os.listdir(base)):
        if os.path.isdir(os.path.join(base, v)):
            for s in sorted(os.listdir(os.path.join(base, v))):
                ours.runs[("reach_target", v, int(s[4:]))] = Run(ours, os.path.join(base, v, s))
    compare_sb3(ours)
    print("SB3 runs (sb3/<variant>/seed<k>.json: evaluations of 10 episodes, as sweep.yaml's eval):")
    sb3 = os.path.join(results, "compare_sb3", "sb3")
    for v in sorted(os.listdir(sb3)):
        rs = []
        for f in sorted(os.listdir(os.path.join(sb3, v))):
            j = json.load(open(os.path.join(sb3, v, f)))
            r = Run.__new__(Run)
            r.window, r.threshold, r.n = ours.window, ours.threshold, ours.eval_episodes
            r.episodes = [int(e) for e, _ in j["evals"]]
            r.counts = []
            for _, x in j["evals"]:
                c = round(x * r.n)
                assert abs(x * r.n - c) < 1e-6
                r.counts.append(c)
            r.smooth = [F(sum(r.counts[max(0, i - r.window + 1):i + 1]),
                          r.n * len(r.counts[max(0, i - r.window + 1):i + 1])) for i in range(len(r.counts))]
            r.wall = j["wall_seconds"]
            rs.append(r)
        reach = [r.first_reach() for r in rs]
        n_r = sum(1 for _, ok in reach if ok)
        print(f"  {v}: final {fmt_ci([r.final() for r in rs])}; episodes to threshold "
              f"{'>= ' if n_r < len(rs) else ''}{fmt_ci([e for e, _ in reach], 0, float('inf'))} "
              f"({', '.join(str(e) for e, _ in reach)}); reached {n_r}/{len(rs)}; wall {rng([r.wall for r in rs])} s")
    print("Studies' run counts:", {k: len(v.runs) for k, v in st.items()})


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "results")
