"""Reading the runs of `rewsac experiment` directories, and the exact tests the analysis
scripts share (standard library only, so they run wherever the runs are)."""
import itertools
import json
import math
import statistics


def rows(d, stream):
    """Every row of RUN_DIR/metrics/STREAM.jsonl (none if the stream is not there)."""
    path = d / "metrics" / f"{stream}.jsonl"
    return [json.loads(l) for l in path.read_text().splitlines()] if path.exists() else []


def finished(d):
    """Whether the run ended (its summary.json is written at the end)."""
    return (d / "summary.json").exists()


def last_5000(d):
    """The paper's Table 1 averages each run over its last 5000 env steps: here the
    evaluations at 15k, 17.5k and 20k, of a finished run. Returns (cell text, value or None)."""
    window = [e["return_mean"] for e in rows(d, "eval") if e["env_step"] >= 15000]
    if not finished(d) or not window:
        return "–", None
    return f"{statistics.mean(window):.0f}", statistics.mean(window)


def spearman(xs, ys):
    """Rank correlation (no ties expected in λ_e; tied weights get their first rank)."""
    def ranks(v):
        order = sorted(range(len(v)), key=lambda i: v[i])
        r = [0] * len(v)
        for rank, i in enumerate(order):
            r[i] = rank
        return r
    rx, ry = ranks(xs), ranks(ys)
    n = len(xs)
    return 1 - 6 * sum((a - b) ** 2 for a, b in zip(rx, ry)) / (n * (n * n - 1))


def permutation_p(xs, ys):
    """Exact two-sided permutation test of mean(xs) − mean(ys): the share of the splits of the
    pooled values into groups of their sizes whose difference is at least as large."""
    pooled, n = xs + ys, len(xs)
    observed = abs(statistics.mean(xs) - statistics.mean(ys))
    splits = list(itertools.combinations(range(len(pooled)), n))
    extreme = 0
    for chosen in splits:
        a = [pooled[i] for i in chosen]
        b = [pooled[i] for i in range(len(pooled)) if i not in chosen]
        extreme += abs(statistics.mean(a) - statistics.mean(b)) >= observed - 1e-12
    return extreme / len(splits)


def sign_flip_p(ds):
    """Exact two-sided sign-flip test of mean(ds) = 0 (per-seed differences): the share of the
    2^n sign patterns whose mean is at least as far from zero."""
    observed = abs(sum(ds))
    extreme = sum(abs(sum(s * d for s, d in zip(f, ds))) >= observed - 1e-12
                  for f in itertools.product((1, -1), repeat=len(ds)))
    return extreme / 2 ** len(ds)


def binomial_p(k, n, p0):
    """Exact two-sided binomial test of k successes in n at chance p0: the probability of every
    outcome no more likely than k's."""
    pmf = [_choose(n, i) * p0 ** i * (1 - p0) ** (n - i) for i in range(n + 1)]
    return min(1.0, sum(q for q in pmf if q <= pmf[k] * (1 + 1e-9)))


def _choose(n, k):
    out = 1
    for i in range(k):
        out = out * (n - i) // (i + 1)
    return out


def welch(xs, ys):
    """Welch's two-sided t-test of mean(xs) = mean(ys): (t, degrees of freedom, p), as
    `rewsac report` computes it."""
    vx, vy = statistics.variance(xs) / len(xs), statistics.variance(ys) / len(ys)
    t = (statistics.mean(xs) - statistics.mean(ys)) / math.sqrt(vx + vy)
    df = (vx + vy) ** 2 / (vx ** 2 / (len(xs) - 1) + vy ** 2 / (len(ys) - 1))
    # P(|T| ≥ |t|) for Student's t with df degrees of freedom is I_{df/(df+t²)}(df/2, 1/2).
    return t, df, _incomplete_beta(df / 2, 0.5, df / (df + t * t))


def _incomplete_beta(a, b, x):
    """The regularised incomplete beta function I_x(a, b), by its continued fraction (modified
    Lentz), on the side of x where the fraction converges fast."""
    if x <= 0 or x >= 1:
        return 0.0 if x <= 0 else 1.0
    if x > (a + 1) / (a + b + 2):
        return 1 - _incomplete_beta(b, a, 1 - x)
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
                     + a * math.log(x) + b * math.log(1 - x)) / a
    tiny, f, c, d = 1e-300, 1.0, 1.0, 0.0
    for i in range(400):
        m = i // 2
        if i == 0:
            num = 1.0
        elif i % 2 == 0:
            num = m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m))
        else:
            num = -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))
        d = 1 + num * d
        d = 1 / (d if abs(d) > tiny else tiny)
        c = 1 + num / c
        c = c if abs(c) > tiny else tiny
        f *= c * d
        if abs(1 - c * d) < 1e-15:
            break
    return front * (f - 1)
