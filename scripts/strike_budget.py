#!/usr/bin/env python3
"""Where a Monte-Carlo strike run's landing error comes from.

    ballstriker --json sim strike --launches 200 --target-m 2.0 > run.json
    python3 scripts/strike_budget.py run.json

Over the hits after the run's learning strikes, a linear regression of the
range error on the line-of-sight reading's error (the reading, one camera's
`estimated_offset_m` or two cameras' `measured_offset_m`, against the
world's `radial_offset_m`), the timing error and the fitted launch speed's
error, all scored against the world's truth (each strike's `truth`: what
the strike itself never saw); prints each source's size, the range's slope on it and its part of
the error, and what none of them explains. Standard library only.
"""
import json
import math
import sys


def timing_ms(s):
    """The contact's timing error (the world's contact less the plan's), ms."""
    t = s["truth"]["contact_time_s"]
    if t is None or s["predicted_strike_time_s"] is None:
        return 0.0
    return 1e3 * (t - s["predicted_strike_time_s"])


def solve(a, b):
    """Least squares by the normal equations (a few columns, well scaled)."""
    n = len(a[0])
    m = [[sum(r[i] * r[j] for r in a) for j in range(n)] for i in range(n)]
    v = [sum(r[i] * y for r, y in zip(a, b)) for i in range(n)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(m[r][c]))
        m[c], m[p], v[c], v[p] = m[p], m[c], v[p], v[c]
        for r in range(n):
            if r != c and m[c][c] != 0.0:
                f = m[r][c] / m[c][c]
                m[r] = [x - f * y for x, y in zip(m[r], m[c])]
                v[r] -= f * v[c]
    return [v[i] / m[i][i] if m[i][i] != 0.0 else 0.0 for i in range(n)]


def rms(xs):
    return math.sqrt(sum(x * x for x in xs) / len(xs)) if xs else float("nan")


def std(xs):
    mu = sum(xs) / len(xs)
    return rms([x - mu for x in xs])


def main(path):
    run = json.load(open(path) if path != "-" else sys.stdin)
    learn = run.get("learn_strikes", 20)
    rows = []
    for s in run["strikes"][learn:]:
        t = s["truth"]
        radial = t["radial_offset_m"]
        if not t["struck"] or t["landing_distance_m"] is None or radial is None:
            continue
        error = t["landing_distance_m"] - s["target_m"]
        if s["measured_offset_m"] is not None:
            reading = s["measured_offset_m"] - radial
        elif s["estimated_offset_m"] is not None:
            # One camera reads the drift beyond its plane: away from it,
            # which is in towards the pan axis.
            reading = s["estimated_offset_m"] + radial
        else:
            reading = -radial
        rows.append((error, reading, timing_ms(s), s["v0_est_mps"] - t["v0_true_mps"]))
    if len(rows) < 5:
        sys.exit(f"{path}: only {len(rows)} hits after the first {learn} strikes")
    e = [r[0] for r in rows]
    cols = [[r[1] for r in rows], [r[2] for r in rows], [r[3] for r in rows]]
    coef = solve([[c[i] for c in cols] + [1.0] for i in range(len(rows))], e)
    fit = [sum(coef[k] * cols[k][i] for k in range(3)) + coef[3] for i in range(len(rows))]
    print(f"{len(rows)} hits after the first {learn}: range error RMS {100 * rms(e):.2f} cm")
    names = [("line-of-sight reading", "cm", 100.0, "m/m"), ("timing", "ms", 1.0, "m/ms"), ("launch speed", "m/s", 1.0, "m/(m/s)")]
    for k, (name, unit, scale, per) in enumerate(names):
        part = std([coef[k] * x for x in cols[k]])
        print(f"  {name}: error RMS {scale * rms(cols[k]):.3g} {unit}, slope {coef[k]:.3g} {per} -> {100 * part:.2f} cm")
    print(f"  the rest: {100 * std([a - b for a, b in zip(e, fit)]):.2f} cm")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
