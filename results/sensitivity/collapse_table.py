#!/usr/bin/env python3
"""Per run of a sweep folder: its largest fall below an earlier peak of the smoothed greedy
success (as `runner report` computes it) and what its TD loss did after its lowest point.

    python3 results/sensitivity/collapse_table.py results/sensitivity > collapse_table.txt

Reads each run's eval.csv (success_rate) and train.csv (mean_loss). The loss is averaged over
blocks of 50 training episodes; blocks before episode 200 are skipped (the loss falls fast
while learning starts). "grew" is the largest block mean after the lowest block over the
lowest block: a collapse goes with a loss that turns and grows."""
import csv
import glob
import os
import sys

WINDOW = 5
BLOCK = 50
SKIP_BLOCKS = 4


def trailing_mean(xs, w):
    return [sum(xs[max(0, i - w + 1):i + 1]) / len(xs[max(0, i - w + 1):i + 1]) for i in range(len(xs))]


def main(root):
    print("run | episodes | final | largest fall (peak at -> lowest at) | loss low (at) | grew")
    for run in sorted(glob.glob(os.path.join(root, "*", "*", "seed*"))):
        if not os.path.exists(os.path.join(run, "eval.csv")):
            continue
        evals = list(csv.DictReader(open(os.path.join(run, "eval.csv"))))
        if not evals:
            continue
        episodes = [int(r["episode"]) for r in evals]
        success = [float(r["success_rate"]) for r in evals]
        peak, peak_at, fall, span = -1.0, None, 0.0, ""
        for e, v in zip(episodes, trailing_mean(success, WINDOW)):
            if v > peak:
                peak, peak_at = v, e
            if peak - v > fall:
                fall, span = peak - v, f"{peak:.2f} at {peak_at} -> {v:.2f} at {e}"
        blocks = {}
        train = list(csv.DictReader(open(os.path.join(run, "train.csv"))))
        for r in train:
            try:
                loss = float(r["mean_loss"])
            except ValueError:
                continue
            if loss == loss:
                blocks.setdefault((int(r["episode"]) - 1) // BLOCK, []).append(loss)
        means = {b: sum(v) / len(v) for b, v in blocks.items() if b >= SKIP_BLOCKS}
        if means:
            low = min(means, key=means.get)
            grew = max(means[b] for b in means if b >= low) / means[low]
            loss_text = f"{means[low]:.1e} ({(low + 1) * BLOCK}) | x{grew:.1f}"
        else:
            loss_text = "- | -"
        final = sum(success[-WINDOW:]) / len(success[-WINDOW:])
        name = os.path.relpath(run, root)
        print(f"{name} | {train[-1]['episode']} | {final:.2f} | {fall:.2f} ({span or 'never fell'}) | {loss_text}")


if __name__ == "__main__":
    main(sys.argv[1])
