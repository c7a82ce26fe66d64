"""Entropy-model throughput and the Model II methods, measured (not asserted).

1. 10⁴ Model I void solves (n̄ spread over the paper's range) in one vmapped, jitted call,
   against a Python loop of ``scipy.optimize.root`` on the same problems (same support,
   same dual, tolerance 1e-12; with and without the analytic Jacobian). Time per solve,
   ratio, and the largest disagreement between the two.
2. Model II by exact enumeration against the transfer operator, for 2 … 6 sizes: time
   (compiled, median of repeats) and the largest error in P_n.

Run:  python benchmarks/entropy.py [--quick] [--json]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from granjax import entropy  # noqa: E402


def _median_time(fn, repeats, clock=time.perf_counter):
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return statistics.median(times), times


def _load():
    try:
        return float(open("/proc/loadavg").read().split()[0])
    except OSError:
        return None


def _scipy_solver(l_max):
    from scipy.optimize import root
    from scipy.special import logsumexp

    k = np.concatenate([np.full(l - 1, float(l)) for l in range(3, l_max + 1)])
    dm = np.concatenate([np.arange(1.0, l) for l in range(3, l_max + 1)])
    x = np.stack([k, dm])

    def solve(nbar, jac):
        lbar = 2 * nbar / (nbar - 2)
        t = np.array([lbar, lbar / 2])
        z = x - t[:, None]

        def f(lam):
            a = -(lam @ z)
            p = np.exp(a - logsumexp(a))
            m = z @ p
            if not jac:
                return m
            cov = (z * p) @ z.T - np.outer(m, m)
            return m, -cov

        out = root(f, np.zeros(2), jac=jac, method="hybr", tol=1e-12)
        a = -(out.x @ z)
        p = np.exp(a - logsumexp(a))
        marg = np.zeros(l_max - 2)
        np.add.at(marg, (k - 3).astype(int), p)
        return out, marg

    return solve


def bench_solves(n_problems, n_scipy, repeats, l_max=14):
    ns = np.linspace(2.6, 4.5, n_problems)  # l̄ from 5.1 to 8.2: the range DEM packings span
    f = jax.jit(jax.vmap(lambda n: entropy.maxent_voids(n, l_max=l_max, throw=False)))
    t0 = time.perf_counter()
    sols = jax.block_until_ready(f(jnp.asarray(ns)))
    compile_s = time.perf_counter() - t0

    def run_jax():
        return jax.block_until_ready(f(jnp.asarray(ns)))

    # Wall time, and process CPU time (all threads): the second is robust to other jobs
    # sharing the two cores, the first is what a user waits.
    load_before = _load()
    t_jax, _ = _median_time(run_jax, repeats)
    cpu_jax, _ = _median_time(run_jax, repeats, clock=time.process_time)
    per_jax = t_jax / n_problems
    per_jax_cpu = cpu_jax / n_problems
    assert bool(jnp.all(sols.converged))

    solve = _scipy_solver(l_max)
    idx = np.linspace(0, n_problems - 1, n_scipy).astype(int)
    rows = {}
    for jac in (False, True):

        def loop(jac=jac):
            return [solve(ns[i], jac) for i in idx]

        t_sp, _ = _median_time(loop, max(1, repeats // 2))
        cpu_sp, _ = _median_time(loop, max(1, repeats // 2), clock=time.process_time)
        results = loop()
        err = max(
            np.abs(m - np.asarray(sols.marginal[i])).max()
            for i, (_, m) in zip(idx, results, strict=True)
        )
        ok = all(o.success for o, _ in results)
        per_sp = t_sp / len(idx)
        rows["scipy_jac" if jac else "scipy"] = {
            "us_per_solve": per_sp * 1e6,
            "cpu_us_per_solve": cpu_sp / len(idx) * 1e6,
            "ratio": per_sp / per_jax,
            "cpu_ratio": cpu_sp / len(idx) / per_jax_cpu,
            "max_abs_diff_marginal": float(err),
            "all_success": bool(ok),
        }
    return {
        "problems": n_problems,
        "l_max": l_max,
        "jax_us_per_solve": per_jax * 1e6,
        "jax_cpu_us_per_solve": per_jax_cpu * 1e6,
        "load_average": [load_before, _load()],
        "jax_compile_s": compile_s,
        "jax_max_iterations": int(sols.iterations.max()),
        "scipy_problems": int(n_scipy),
        **rows,
    }


def _sizes(r):
    # r sizes from 1.0 to 1.5 (the paper's size ratio), equal number fractions.
    d = np.linspace(1.0, 1.5, r) if r > 1 else np.array([1.0])
    f = np.full(r, 1.0 / r)
    return d, f


def bench_model2(max_sizes, repeats, n_cap=8, bins=2048):
    rows = []
    for r in range(2, max_sizes + 1):
        d, f = _sizes(r)
        # n_cap = 8: seven 1.0-disks fit around a 1.5-disk, eight do not (n_max = 7).
        row = {"sizes": r, "n_cap": n_cap, "sets_exact": int(r**n_cap), "bins": bins}
        for method in ("exact", "transfer"):
            t0 = time.perf_counter()
            out = entropy.packing_prior(d, f, 0.5, n_cap=n_cap, method=method, bins=bins)
            jax.block_until_ready(out.marginal)
            first = time.perf_counter() - t0
            t, _ = _median_time(
                lambda method=method, d=d, f=f: jax.block_until_ready(
                    entropy.packing_prior(d, f, 0.5, n_cap=n_cap, method=method, bins=bins).marginal
                ),
                repeats,
            )
            row[f"{method}_s"] = t
            row[f"{method}_first_call_s"] = first
            row[f"{method}_marginal"] = np.asarray(out.marginal)
        row["max_abs_error"] = float(np.abs(row["exact_marginal"] - row["transfer_marginal"]).max())
        row["mean_exact"] = float(np.sum(np.arange(2, n_cap + 1) * row["exact_marginal"]))
        row["mean_transfer"] = float(np.sum(np.arange(2, n_cap + 1) * row["transfer_marginal"]))
        del row["exact_marginal"], row["transfer_marginal"]
        rows.append(row)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer scipy problems and sizes")
    ap.add_argument("--json", action="store_true", help="print one JSON line at the end")
    args = ap.parse_args()
    n_scipy = 300 if args.quick else 2000
    repeats = 3 if args.quick else 7
    solves = bench_solves(10_000, n_scipy, repeats)
    model2 = bench_model2(4 if args.quick else 6, 3 if args.quick else 5)
    out = {
        "machine": {
            "cpus": jax.local_device_count(),
            "platform": platform.processor() or platform.machine(),
            "jax": jax.__version__,
        },
        "solves": solves,
        "model2": model2,
    }
    print(
        f"10^4 vmapped Model I solves: {solves['jax_us_per_solve']:.2f} us/solve "
        f"(compile {solves['jax_compile_s']:.2f} s, "
        f"max {solves['jax_max_iterations']} iterations)"
    )
    print(
        f"  (CPU time {solves['jax_cpu_us_per_solve']:.2f} us/solve; load {solves['load_average']})"
    )
    for key in ("scipy", "scipy_jac"):
        r = solves[key]
        print(
            f"  {key:10s} {r['us_per_solve']:9.1f} us/solve  ratio {r['ratio']:7.1f}x  "
            f"(CPU {r['cpu_us_per_solve']:.1f} us, ratio {r['cpu_ratio']:.1f}x)  "
            f"max |dP| {r['max_abs_diff_marginal']:.1e}"
        )
    print("Model II exact vs transfer (n_cap 8):")
    for r in model2:
        print(
            f"  r={r['sizes']}: exact {r['exact_s'] * 1e3:8.2f} ms ({r['sets_exact']} sets)  "
            f"transfer {r['transfer_s'] * 1e3:8.2f} ms  max |dP_n| {r['max_abs_error']:.2e}"
        )
    if args.json:
        print(json.dumps(out))


if __name__ == "__main__":
    main()
