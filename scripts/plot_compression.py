#!/usr/bin/python3
"""Plots of the compression benchmark (frach2_bench_compress --csv PREFIX; benchmarks/compression.md).

    /usr/bin/python3 scripts/plot_compression.py PREFIX [OUTDIR]
    (Debian's python3 has matplotlib; a pyenv python3 first on PATH may not)

reads PREFIX_table1.csv, PREFIX_fig6.csv and PREFIX_ranks.csv and writes
  compression_fig5a_times.png     interpolation / compression time vs N (paper Fig. 5a)
  compression_fig5b_memory.png    dense and low-rank memory before/after vs N (Fig. 5b),
                                  total vs the paper's Table 1
  compression_fig6a_memory_eps.png  low-rank memory vs eps (Fig. 6a), with c |log eps|^2
  compression_fig6b_ranks.png     maximum rank per level for eps = 1e-2, 1e-4, 1e-6 (Fig. 6b)
  compression_apply.png           apply time (1 and 16 vectors) vs N
"""
import csv
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def main():
    if len(sys.argv) < 2:
        print(__doc__)
        return 2
    prefix = sys.argv[1]
    out = sys.argv[2] if len(sys.argv) > 2 else os.path.dirname(prefix) or "."
    os.makedirs(out, exist_ok=True)
    t1 = read(prefix + "_table1.csv")
    f6 = read(prefix + "_fig6.csv")
    lean = [r for r in t1 if r["path"] == "lean"]
    two = [r for r in t1 if r["path"] == "two-phase"]
    N = [int(r["N"]) for r in lean]

    if lean:
        plt.figure(figsize=(6, 4.5))
        plt.loglog(N, [float(r["t_interp_s"]) for r in lean], "o-", label="interpolation (lean build)")
        plt.loglog(N, [float(r["t_compress_s"]) for r in lean], "s-", label="compression (lean build)")
        plt.loglog(N, [float(r["t_interp_s"]) + float(r["t_compress_s"]) for r in lean], "k^-", label="total")
        if two:
            plt.loglog([int(r["N"]) for r in two], [float(r["t_interp_s"]) for r in two], "o--",
                       mfc="none", label="buildH2Matrix (two-phase)")
            plt.loglog([int(r["N"]) for r in two], [float(r["t_compress_s"]) for r in two], "s--",
                       mfc="none", label="compress() (two-phase)")
        ref = float(lean[0]["t_interp_s"]) + float(lean[0]["t_compress_s"])
        plt.loglog(N, [ref * n / N[0] for n in N], ":", color="grey", label="O(N)")
        plt.xlabel("N")
        plt.ylabel("seconds (2-core VM, shared)")
        plt.title("Fig. 5a: construction time, eps = 1e-5")
        plt.legend(fontsize=8)
        plt.grid(True, which="both", alpha=0.3)
        plt.tight_layout()
        plt.savefig(os.path.join(out, "compression_fig5a_times.png"), dpi=120)
        plt.close()

        plt.figure(figsize=(6, 4.5))
        plt.loglog(N, [float(r["dense_after_GB"]) for r in lean], "o-", label="dense")
        plt.loglog(N, [float(r["lowrank_before_GB"]) for r in lean], "s--", label="low rank, interpolation (m = 10)")
        plt.loglog(N, [float(r["lowrank_after_GB"]) for r in lean], "s-", label="low rank, compressed 1e-5")
        plt.loglog(N, [float(r["total_after_GB"]) for r in lean], "k^-", label="total (this code)")
        pg = [(int(r["N"]), float(r["paper_GB"])) for r in lean if float(r["paper_GB"]) > 0]
        if pg:
            plt.loglog([a for a, _ in pg], [b for _, b in pg], "rx--", label="paper Table 1 total")
            plt.loglog([a for a, _ in pg], [0.5 * b for _, b in pg], "r:", label="half of the paper")
        plt.xlabel("N")
        plt.ylabel("GB")
        plt.title("Fig. 5b / Table 1: memory")
        plt.legend(fontsize=8)
        plt.grid(True, which="both", alpha=0.3)
        plt.tight_layout()
        plt.savefig(os.path.join(out, "compression_fig5b_memory.png"), dpi=120)
        plt.close()

        plt.figure(figsize=(6, 4.5))
        plt.loglog(N, [1e3 * float(r["apply1_s"]) for r in lean], "o-", label="1 vector")
        plt.loglog(N, [1e3 * float(r["apply16_s"]) / 16 for r in lean], "s-", label="16 vectors (per vector)")
        plt.xlabel("N")
        plt.ylabel("ms")
        plt.title("apply of the compressed operator (1 thread)")
        plt.legend(fontsize=8)
        plt.grid(True, which="both", alpha=0.3)
        plt.tight_layout()
        plt.savefig(os.path.join(out, "compression_apply.png"), dpi=120)
        plt.close()

    if f6:
        eps = [float(r["eps"]) for r in f6]
        mem = [float(r["lowrank_GB"]) for r in f6]
        plt.figure(figsize=(6, 4.5))
        plt.loglog(eps, mem, "o-", label="low-rank memory (N = %s)" % f6[0]["N"])
        # |log eps|^2 through the eps = 1e-4 point
        i4 = min(range(len(eps)), key=lambda i: abs(math.log10(eps[i]) + 4))
        c = mem[i4] / math.log(eps[i4]) ** 2
        plt.loglog(eps, [c * math.log(e) ** 2 for e in eps], "k:", label="c |log eps|^2 (paper)")
        c4 = mem[i4] / math.log(eps[i4]) ** 4
        plt.loglog(eps, [c4 * math.log(e) ** 4 for e in eps], "k--", label="c |log eps|^4 (k^2 couplings)")
        plt.gca().invert_xaxis()
        plt.xlabel("eps")
        plt.ylabel("GB")
        plt.title("Fig. 6a: low-rank memory vs tolerance")
        plt.legend(fontsize=8)
        plt.grid(True, which="both", alpha=0.3)
        plt.tight_layout()
        plt.savefig(os.path.join(out, "compression_fig6a_memory_eps.png"), dpi=120)
        plt.close()

        plt.figure(figsize=(6, 4.5))
        for r in f6:
            e = float(r["eps"])
            if any(abs(math.log10(e) - x) < 1e-6 for x in (-2, -4, -6)):
                ranks = [int(v) for v in r["max_rank_per_level"].split()]
                plt.plot(range(len(ranks)), ranks, "o-", label="eps = %.0e" % e)
        plt.xlabel("level")
        plt.ylabel("maximum rank")
        plt.title("Fig. 6b: maximum rank per level (N = %s)" % f6[0]["N"])
        plt.legend(fontsize=8)
        plt.grid(True, alpha=0.3)
        plt.tight_layout()
        plt.savefig(os.path.join(out, "compression_fig6b_ranks.png"), dpi=120)
        plt.close()
    print("wrote PNGs to", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
