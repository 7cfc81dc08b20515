#!/usr/bin/env python3
"""The paper's Figs. 8 and 9 (section 4): the hyperpower approximate inverse of the 2D
fractional operator on a regular grid of N = 65,536 particles, sigma = 1e-3 and 1e-4, every
iterate built to 1e-5, and CG on -A U = 1 with the diagonal and the two inverses.

    scripts/paper/fig8_9.py [--bench build/packages/core/frach2_bench_inverse]
                            [--out benchmarks/inverse/fig8_9] [--n 65536]
                            [--sigmas 1e-3,1e-4] [--quick] [--fresh] [--check]

Runs frach2_bench_inverse once per sigma (skipped when its log is already
complete: --fresh reruns), then writes
    fig8a.png  ||At X_p - I||_2 per iteration and the time of each, both sigma
    fig8b.png  the maximum rank per level of the returned inverses
    fig9.png   CG's relative residual per iteration: diagonal and the two inverses
    fig8_9.csv one row per (sigma, iteration) with the paper's numbers beside ours
The paper's iterations are five of order 16; ours are ten of order 4, the same polynomial
((1 - mu)^16 = ((1 - mu)^4)^4, README "Approximate inverse").  --quick: N = 4,096 (a test).
--check: exit 1 unless every run converged and each inverse beats the diagonal in CG.
"""
import argparse
import csv
import os
import re
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
SIGMAS = (1e-3, 1e-4)
# Paper, section 4 (P100, order 16, five iterations at 1e-5): first iteration 56 s, last 763 s,
# 1,771 s in all (the text gives these for the runs of Fig. 8a).
PAPER = {"first_s": 56.0, "last_s": 763.0, "total_s": 1771.0}
# CG with the diagonal is only drawn (Fig. 9): it needs thousands of iterations to 1e-9 already at
# N = 4,096 and several times more at 65,536 (benchmarks/inverse.md), so it stops after this many.
DIAG_MAXIT = 3000

ITER = re.compile(r"approximate inverse: iteration (\d+) \(order (\d+)\): \|\|At X - I\|\|_2 ~ ([0-9.e+-]+).*?, "
                  r"([0-9.]+) s \(products ([0-9.]+) s, (\d+) columns.*?\), ([0-9.]+) MB")
RANKS = re.compile(r"preconditioner 2: max rank per level((?: \d+)+)")
DONE = re.compile(r"approximate inverse: done, \|\|At X - I\|\|_2 ~ ([0-9.e+-]+) \((\d+) iterations, ([0-9.]+) s")


def bench_command(exe, n, sigma, history):
    if not os.access(exe, os.X_OK):
        sys.exit("fig8_9: %s not found or not executable (build first: scripts/build.sh)" % exe)
    return [exe, str(n), "--dim", "2", "--half-width", "4", "--m", "12", "--eps", "1e-6", "--sigma", repr(sigma),
            "--order", "4", "--fixed", "10", "--iterate-eps", "1e-5", "--only-fixed", "--history", history,
            "--diag-maxit", str(DIAG_MAXIT)]


def parse(log):
    its, ranks, done = [], None, None
    with open(log) as f:
        for line in f:
            m = ITER.search(line)
            if m:
                its.append({"iteration": int(m.group(1)), "order": int(m.group(2)), "residual": float(m.group(3)),
                            "seconds": float(m.group(4)), "products_s": float(m.group(5)),
                            "columns": int(m.group(6)), "mb": float(m.group(7))})
            m = RANKS.search(line)
            if m:
                ranks = [int(x) for x in m.group(1).split()]
            m = DONE.search(line)
            if m:
                done = {"residual": float(m.group(1)), "iterations": int(m.group(2)), "seconds": float(m.group(3))}
    return its, ranks, done


def read_history(path):
    h = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            h.setdefault(r["preconditioner"], []).append(float(r["relative_residual"]))
    return h


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bench", default=os.path.join(REPO, "build", "packages", "core", "frach2_bench_inverse"))
    ap.add_argument("--out", default=None)
    ap.add_argument("--n", type=int, default=65536)
    ap.add_argument("--sigmas", default=",".join(repr(x) for x in SIGMAS),
                    help="comma-separated regularizations (default both of the paper's)")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--fresh", action="store_true")
    ap.add_argument("--check", action="store_true")
    a = ap.parse_args()
    n = 4096 if a.quick else a.n
    out = a.out or os.path.join(REPO, "benchmarks", "inverse", "fig8_9" + ("_quick" if a.quick else ""))
    os.makedirs(out, exist_ok=True)
    runs = {}
    sigmas = [float(x) for x in a.sigmas.split(",") if x]
    for sigma in sigmas:
        tag = "N%d_sigma%g" % (n, sigma)
        log, hist = os.path.join(out, tag + ".log"), os.path.join(out, tag + "_cg.csv")
        if a.fresh or not (os.path.exists(log) and os.path.exists(hist) and parse(log)[1] is not None):
            cmd = bench_command(a.bench, n, sigma, hist)
            print("fig8_9: N = %d, sigma = %g: %s" % (n, sigma, " ".join(cmd)), flush=True)
            t0 = time.time()
            with open(log, "w") as f:
                rc = subprocess.call(cmd, stdout=f, stderr=subprocess.STDOUT)
            print("fig8_9:   %.0f s, exit %d, log %s" % (time.time() - t0, rc, log), flush=True)
            if rc != 0:
                sys.exit("fig8_9: the benchmark failed (see %s)" % log)
        else:
            print("fig8_9: N = %d, sigma = %g: done before (%s; --fresh reruns)" % (n, sigma, log))
        its, ranks, done = parse(log)
        runs[sigma] = {"its": its, "ranks": ranks, "done": done, "cg": read_history(hist)}

    with open(os.path.join(out, "fig8_9.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["N", "sigma", "iteration", "order", "residual", "seconds", "products_s", "columns", "MB",
                    "paper_first_s", "paper_last_s", "paper_total_s"])
        for sigma, r in runs.items():
            for it in r["its"]:
                w.writerow([n, sigma, it["iteration"], it["order"], it["residual"], it["seconds"], it["products_s"],
                            it["columns"], it["mb"], PAPER["first_s"], PAPER["last_s"], PAPER["total_s"]])
    print("fig8_9: wrote %s" % os.path.join(out, "fig8_9.csv"))
    for sigma, r in runs.items():
        d = r["done"] or {}
        cg = {k: len(v) for k, v in r["cg"].items() if v}
        print("fig8_9: sigma = %g: %s iterations, ||At X - I|| ~ %s, %s s (paper %.0f s for five of order 16); CG %s; "
              "max rank per level %s" % (sigma, d.get("iterations"), d.get("residual"), d.get("seconds"),
                                         PAPER["total_s"], cg, r["ranks"]))

    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # the numbers and the check do not need it
        print("fig8_9: figures not drawn (%s; apt-get install python3-matplotlib)" % e)
        plt = None
    if plt is not None:
        draw(plt, runs, sigmas, n, out)
    if a.check:
        check(runs)


def draw(plt, runs, sigmas, n, out):
    """fig8a.png, fig8b.png and fig9.png in out."""
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for sigma, r in runs.items():
        x = [it["iteration"] for it in r["its"]]
        ax[0].semilogy(x, [it["residual"] for it in r["its"]], marker="o", label="sigma = %g" % sigma)
        ax[1].bar([xi + (0.2 if sigma == min(sigmas) and len(sigmas) > 1 else -0.2) for xi in x],
                  [it["seconds"] for it in r["its"]],
                  width=0.4, label="sigma = %g" % sigma)
    ax[0].set_xlabel("iteration (order 4; two = one of the paper's order 16)")
    ax[0].set_ylabel("||At X_p - I||_2 (estimate)")
    ax[1].set_xlabel("iteration")
    ax[1].set_ylabel("seconds (2-core VM)")
    for a_ in ax:
        a_.legend()
        a_.grid(True, alpha=0.3)
    fig.suptitle("Fig. 8a: hyperpower iterates, N = %d, iterates at 1e-5 (paper: 56 s first, 763 s last, "
                 "1,771 s total on a P100)" % n, fontsize=9)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "fig8a.png"), dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for sigma, r in runs.items():
        if r["ranks"]:
            lv = [i for i, v in enumerate(r["ranks"]) if v > 0]
            ax.plot(lv, [r["ranks"][i] for i in lv], marker="s", label="sigma = %g" % sigma)
    ax.set_xlabel("level")
    ax.set_ylabel("maximum rank")
    ax.set_title("Fig. 8b: max rank per level of the returned inverses", fontsize=9)
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "fig8b.png"), dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4.5))
    first = runs[sigmas[0]]["cg"].get("diagonal", [])
    ax.semilogy(range(1, len(first) + 1), first, label="diagonal")
    for sigma, r in runs.items():
        h = r["cg"].get("preconditioner 2", [])
        ax.semilogy(range(1, len(h) + 1), h, label="approximate inverse, sigma = %g" % sigma)
    ax.set_xscale("log")
    ax.set_xlabel("CG iteration")
    ax.set_ylabel("||r|| / ||b||")
    ax.set_title("Fig. 9: CG on -A U = 1, N = %d" % n, fontsize=9)
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "fig9.png"), dpi=110)
    plt.close(fig)
    print("fig8_9: wrote fig8a.png, fig8b.png, fig9.png in %s" % out)


def check(runs):
    """Exit 1 unless every sigma gave an inverse with ||At X - I|| < 1 that beats the diagonal in CG."""
    bad = []
    for sigma, r in runs.items():
        d, cg = r["done"], r["cg"]
        if not d or not d["residual"] < 1:
            bad.append("sigma %g: no inverse with ||At X - I|| < 1" % sigma)
        nd, ni = len(cg.get("diagonal", [])), len(cg.get("preconditioner 2", []))
        if not (0 < ni < nd):
            bad.append("sigma %g: CG with the inverse (%d) not below the diagonal (%d)" % (sigma, ni, nd))
    if bad:
        sys.exit("fig8_9: check failed: " + "; ".join(bad))
    print("fig8_9: check passed")


if __name__ == "__main__":
    main()
