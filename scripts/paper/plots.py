"""The paper's figures from frach2's outputs (used by paper.py; matplotlib, Debian's
python3-matplotlib).  Axes and labels follow the paper's Figs. 10-14."""
import csv

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402

MARKERS = {1.1: "o", 1.5: "s", 1.9: "^"}
COLOURS = {1.1: "tab:blue", 1.5: "tab:red", 1.9: "tab:green"}


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print("paper: wrote %s" % path)


def read_profile(path):
    """x, u (and exact, if the file has it) of a frach2 profile CSV (the line y = 0)."""
    cols = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            for k, v in r.items():
                cols.setdefault(k, []).append(float(v))
    return cols


def l1_error_vs_nx(err, path):
    """Fig. 11: the L1 error (21) against Nx, log-log, dense and H2 for each alpha, with the
    second-order slope.  err: {(op, alpha, Nx): error}."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    alphas = sorted({a for (_, a, _) in err})
    for a in alphas:
        for op, style in (("dense", "-"), ("h2", "--")):
            pts = sorted((nx, e) for (o, aa, nx), e in err.items() if o == op and aa == a)
            if pts:
                ax.loglog([p[0] for p in pts], [p[1] for p in pts], style, marker=MARKERS.get(a, "x"),
                          color=COLOURS.get(a), mfc="none" if op == "h2" else None,
                          label="%s, alpha = %.1f" % ("dense" if op == "dense" else "H2", a))
    nxs = sorted({nx for (_, _, nx) in err})
    if len(nxs) >= 2:
        e0 = max(err.values())
        ax.loglog([nxs[0], nxs[-1]], [e0, e0 * (nxs[0] / nxs[-1]) ** 2], "k:", label="slope 2")
    ax.set_xlabel("$N_x$")
    ax.set_ylabel("$L_1$ error (21)")
    ax.set_title("Case 1: error against resolution")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    _save(fig, path)


def profiles(profiles, path, title):
    """Fig. 10 / 13: u along y = 0 for each alpha.  profiles: {alpha: (Nx, profile CSV)};
    an 'exact' column (Case 1: the fundamental solution) is drawn as a line."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for a, (nx, f) in sorted(profiles.items()):
        p = read_profile(f)
        ax.plot(p["x"], p["u"], MARKERS.get(a, "x"), color=COLOURS.get(a), ms=3, mfc="none",
                label="alpha = %.1f (Nx = %d)" % (a, nx))
        if "exact" in p:
            ax.plot(p["x"], p["exact"], "-", color=COLOURS.get(a), lw=0.8)
    ax.set_xlabel("x")
    ax.set_ylabel("u(x, 0)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def histories(files, path):
    """Fig. 12: the relative change (25) of u at the origin against pseudo-time, log scale.
    files: {alpha: history CSV (step, t, u_origin, delta_u)}."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for a, f in sorted(files.items()):
        h = read_profile(f)
        pts = [(t, abs(d)) for t, d in zip(h["t"], h["delta_u"]) if d == d and 0 < abs(d) < float("inf")]
        ax.semilogy([p[0] for p in pts], [p[1] for p in pts], "-", color=COLOURS.get(a), label="alpha = %.1f" % a)
    ax.set_xlabel("pseudo-time t")
    ax.set_ylabel("|relative change (25)| of u(0)")
    ax.set_title("Case 2: convergence of the pseudo-transient run")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def transient_vs_steady(transient, steady, path):
    """Fig. 14: the pseudo-transient profiles at t = 64 (points) beside the steady solution (lines)."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for a in sorted(transient):
        p = read_profile(transient[a])
        q = read_profile(steady[a])
        ax.plot(p["x"], p["u"], MARKERS.get(a, "x"), color=COLOURS.get(a), ms=3, mfc="none",
                label="alpha = %.1f, pseudo-transient" % a)
        ax.plot(q["x"], q["u"], "-", color=COLOURS.get(a), lw=0.8, label="alpha = %.1f, steady (CG)" % a)
    ax.set_xlabel("x")
    ax.set_ylabel("u(x, 0)")
    ax.set_title("Case 2: pseudo-transient (t = 64) and steady solutions", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    _save(fig, path)
