"""rliable's numbers on random score matrices, for maps-eval's differential test.

Writes one JSON file with, for each case (a few methods' score matrices of runs x tasks):
- rliable's point estimates (IQM, median, mean, optimality gap), probability of improvement
  for the first two methods of each case (for every pair in the one-task "pairwise" case,
  the comparisons of `maps report`'s pairwise table), and score distributions at fixed
  thresholds;
- their stratified-bootstrap distributions (rliable's StratifiedBootstrap and
  StratifiedIndependentBootstrap, numpy's global RNG seeded) summarised by the percentiles at
  0.5, 2.5, 4.5, 95.5, 97.5 and 99.5 (the 2.5 and 97.5 ones are rliable's 95% percentile
  interval), against which maps-eval's own 95% intervals are checked;
- "replay" intervals from a few resamples together with the exact resample indices rliable
  drew, which maps-eval must reproduce to rounding error;
- scipy.stats.t.ppf values for the Student-t quantile.

    python3 python/rliable_reference.py --out crates/maps-eval/tests/fixtures/rliable.json \
        --seed 0 --reps 10000 --poi-reps 2000

The committed fixture was made with that command (rliable 1.2.0, arch 7.2.0, numpy 2.2.6,
scipy 1.17.1; python/requirements-report.txt); scripts/test.sh also runs it live on a fresh
seed.
"""

import argparse
import itertools
import json

import numpy as np
import scipy.stats
from rliable import library as rly
from rliable import metrics

TAUS = [round(x, 6) for x in np.linspace(0.0, 1.5, 16)]


def aggregates(scores):
    return np.array([
        metrics.aggregate_iqm(scores),
        metrics.aggregate_median(scores),
        metrics.aggregate_mean(scores),
        metrics.aggregate_optimality_gap(scores),
    ])


def cases(rng):
    """Score matrices (runs x tasks) per method: grid-like scores with ties at 0 and 1,
    Atari-like human-normalised scores, and methods with different numbers of runs."""
    grid = {}
    for k, (p_solve, lo) in enumerate([(0.3, 0.0), (0.6, 0.4), (0.8, 0.7)]):
        solved = rng.random((10, 5)) < p_solve
        partial = np.round(lo + (1 - lo) * rng.random((10, 5)), 2)
        scores = np.where(solved, 1.0, partial)
        scores[rng.random((10, 5)) < 0.1] = 0.0
        grid[f"method{k}"] = scores
    atari = {
        "scratch": rng.normal(0.65, 0.2, size=(5, 1)),
        "maps": rng.normal(1.2, 0.5, size=(5, 1)),
    }
    unequal = {
        "a": rng.random((7, 3)),
        "b": rng.random((4, 3)) * 0.8 + 0.1,
    }
    # One task, grid-like scores on a coarse lattice (many ties), 5, 5 and 3 runs: the
    # per-task pairwise comparisons of the report.
    pairwise = {
        name: np.round(rng.random((n, 1)) * 4 + shift, 0) / 4
        for name, n, shift in [("a", 5, 0.0), ("b", 5, 0.5), ("c", 3, 0.0)]
    }
    pairwise = {k: np.clip(v, 0.0, 1.0) + 0.0 for k, v in pairwise.items()}
    return {"grid": grid, "atari": atari, "unequal": unequal, "pairwise": pairwise}


class Recorder:
    """Records what np.random.choice returns (rliable's bootstraps draw their indices with
    it), so that the Rust side can apply the same resamples."""

    def __init__(self):
        self.draws = []
        self._choice = np.random.choice

    def __enter__(self):
        def choice(*args, **kwargs):
            out = self._choice(*args, **kwargs)
            self.draws.append(out.tolist())
            return out

        np.random.choice = choice
        return self

    def __exit__(self, *exc):
        np.random.choice = self._choice


LEVELS = [0.5, 2.5, 4.5, 95.5, 97.5, 99.5]


def distribution(bs, func, reps):
    """Percentiles (LEVELS) of a statistic's bootstrap distribution, one row per output."""
    values = bs.apply(func, reps)
    return np.percentile(values, LEVELS, axis=0).T.tolist()


def intervals(point, ci):
    return [[float(p), float(lo), float(hi)] for p, lo, hi in zip(point, ci[0], ci[1])]


def poi(x, y):
    return np.array([metrics.probability_of_improvement(x, y)])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reps", type=int, default=2000)
    # scipy's Mann-Whitney test per task and resample makes these the slow intervals.
    ap.add_argument("--poi-reps", type=int, default=1000)
    ap.add_argument("--replay-reps", type=int, default=40)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    out = {"seed": args.seed, "reps": args.reps, "poi_reps": args.poi_reps, "taus": TAUS,
           "levels": LEVELS, "cases": {}}
    for name, methods in cases(rng).items():
        case = {"methods": {}, "improvement": []}
        for m, scores in methods.items():
            np.random.seed(args.seed)
            bs = rly.StratifiedBootstrap(scores)
            agg = distribution(bs, aggregates, args.reps)
            np.random.seed(args.seed + 1)
            prof = distribution(
                rly.StratifiedBootstrap(scores),
                lambda s: rly.score_distributions(s, TAUS), args.reps)
            np.random.seed(args.seed + 2)
            with Recorder() as rec:
                rpoint, rci = rly.get_interval_estimates(
                    {m: scores}, aggregates, reps=args.replay_reps)
            case["methods"][m] = {
                # rows: runs, columns: tasks (rliable's layout)
                "scores": scores.tolist(),
                "aggregates": aggregates(scores).tolist(),
                "aggregates_bootstrap": agg,
                "profile": rly.score_distributions(scores, TAUS).tolist(),
                "profile_bootstrap": prof,
                "replay": {
                    "indices": rec.draws,
                    "aggregates": intervals(rpoint[m], rci[m]),
                },
            }
        # One pair per case (scipy's Mann-Whitney test per task and resample is slow), every
        # pair in the one-task case.
        names = list(methods)
        pairs = itertools.combinations(names, 2) if name == "pairwise" else [names[:2]]
        for x, y in pairs:
            pair = [methods[x], methods[y]]
            np.random.seed(args.seed + 3)
            dist = distribution(rly.StratifiedIndependentBootstrap(*pair), poi, args.poi_reps)
            np.random.seed(args.seed + 4)
            with Recorder() as rec:
                rpoint, rci = rly.get_interval_estimates(
                    {"p": pair}, poi, reps=args.replay_reps)
            case["improvement"].append({
                "x": x,
                "y": y,
                "value": float(poi(*pair)[0]),
                "bootstrap": dist[0],
                "replay": {
                    # per resample: x's indices, then y's
                    "indices": rec.draws,
                    "value": intervals(rpoint["p"], rci["p"])[0],
                },
            })
        out["cases"][name] = case
    out["t_quantiles"] = [
        [p, df, float(scipy.stats.t.ppf(p, df))]
        for df in list(range(1, 31)) + [40, 60, 100, 1000, 2.5, 7.5]
        for p in [0.6, 0.9, 0.95, 0.975, 0.995]
    ]
    with open(args.out, "w") as f:
        json.dump(out, f, separators=(",", ":"))
        f.write("\n")


if __name__ == "__main__":
    main()
