#!/usr/bin/env python3
"""Reproduce the paper's Section 5 (Boukaram et al., CMAME 2020) with frach2.

    python3 scripts/paper/paper.py [ITEM ...] [--quick] [--out DIR] [--frach2 PATH] [--dry-run]
                                   [--fresh] [--check case1_dense_reference.csv]

ITEM: table3, fig10, fig11 (Case 1), fig12, fig13, fig14 (Case 2), 3d (Case 1 in three
dimensions, past the paper), nx1281 (Case 1 at Nx = 1,281, N = 1,640,961, past the paper), or
all (the default: the paper's items, not the two past it).
Each item runs the frach2 cases it needs (one process per case, its JSON summary, profile
CSV and log under DIR/runs/), skips the cases whose summary is already there (so a stopped
run resumes where it stopped), and writes its table as CSV and Markdown under DIR with the
paper's numbers beside ours, and its figure as PNG (if matplotlib is installed: Debian's
python3-matplotlib, scripts/install-deps.sh).

--quick: the small configuration (Nx = 41, 81; the CI test, test/CMakeLists.txt), whose
numbers are checked against the reference CSVs (--check).  Without it: the paper's sizes
(Nx up to 641: about an hour on a 2-core machine; the estimate is printed first).
The operator accuracy is the problem's (README "Accuracy"): the transient cases use the
H2 operator compressed to 1e-6, the steady solve frach2's steady defaults.
"""
import argparse
import csv
import json
import math
import os
import shlex
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)

ALPHAS = (1.1, 1.5, 1.9)

# The paper's Table 3 (28-core workstation): Nx -> (DD, H2 alpha 1.1, 1.5, 1.9).
PAPER_TABLE3 = {
    "form_s": {41: (1, 17, 18, 18), 81: (1, 17, 18, 18), 161: (4, 24, 25, 25), 321: (30, 49, 49, 50),
               641: (None, 124, 122, 121)},
    "integrate_s": {41: (0.2, 4, 4, 4.1), 81: (5.6, 4.3, 4, 3.9), 161: (96, 18, 16, 15),
                    321: (1700, 76, 70, 66), 641: (None, 606, 569, 560)},
    "workspace_GB": {41: (0.021, 0.014, 0.014, 0.013), 81: (0.32, 0.074, 0.072, 0.066),
                     161: (5, 0.341, 0.329, 0.297), 321: (79.1, 1.457, 1.406, 1.26),
                     641: (None, 6.041, 5.82, 5.205)},
}

# Seconds per unit of work on the 2-core development machine (measured, benchmarks/paper/README.md):
# H2 Case 1 ~ 3.6e-4 s per particle (Nx = 641: 149 s), dense ~ 3e-7 s per matrix entry.
RATE_H2_CASE1 = 3.6e-4
RATE_DENSE_CASE1 = 3.0e-7
# Case 2 pseudo-transient (25,600 explicit Euler steps, H2 at 1e-6): ~1.2e-7 s per particle
# and step; the steady solve (H2 at 1e-10, block Jacobi CG): ~1e-3 s per particle.
RATE_H2_CASE2_STEP = 1.2e-7
RATE_H2_CASE2_STEADY = 1e-3
# The steady solve preconditioned by the approximate inverse (frach2's defaults): ~0.015 s per
# particle at Nx = 161 (inversion ~335 s, forming the operator ~20 s, benchmarks/inverse.md).
RATE_H2_CASE2_INVERSE = 1.5e-2


class Case:
    """One frach2 run: a name, its --set overrides, and a time estimate."""

    def __init__(self, name, sets, estimate_s, history=False):
        self.name, self.sets, self.estimate_s, self.history = name, sets, estimate_s, history


def base_sets(problem, alpha, nx, operator):
    """The --set overrides every case shares."""
    return {
        "Problem": problem,
        "Discretization/Nx": str(nx),
        "Discretization/Alpha": str(alpha),
        "Operator/Type": operator,
        "Output/Progress": "false",
    }


def case1(op, alpha, nx, dim=2):
    n = nx ** dim
    sets = base_sets("Case 1 transient", alpha, nx, "Dense" if op == "dense" else "H2")
    if op == "h2":
        sets["Operator/H2/Compression tolerance"] = "1e-6"
    est = RATE_DENSE_CASE1 * n * n if op == "dense" else RATE_H2_CASE1 * n
    if dim == 3:
        # m = 6 (216 interpolation points per box) keeps the 3D operator error near 1e-6 (up to
        # Nx = 41, where Automatic m rebuilt with m = 8).  Above Nx = 41 m stays 6 (Automatic m
        # off; the measured error is in the summary): with m = 8 the compression's weights (a QR
        # of ~10^5 x 512 per upper node) take far too long at 64^3 (benchmarks/paper/README.md).
        # m = 10 would mean ranks of 1,000 before compression.
        sets["Discretization/Dimension"] = "3"
        sets["Operator/H2/Chebyshev points per dimension"] = "6"
        if nx > 41:
            sets["Operator/Automatic m"] = "false"
        est *= 3
    return Case("case1_%s%s_a%.1f_nx%d" % (op, "_3d" if dim == 3 else "", alpha, nx), sets, est)


def case1_grid(quick):
    dense = (41, 81) if quick else (41, 81, 161)
    h2 = (41, 81) if quick else (41, 81, 161, 321, 641)
    cases = []
    for a in ALPHAS:
        cases += [case1("dense", a, nx) for nx in dense]
        cases += [case1("h2", a, nx) for nx in h2]
    return cases


def case1_3d_grid(quick):
    dense = (9, 13) if quick else (9, 13, 17, 21, 25)
    h2 = (9, 13) if quick else (9, 13, 17, 21, 25, 33, 41, 64)
    return [case1("dense", 1.5, nx, 3) for nx in dense] + [case1("h2", 1.5, nx, 3) for nx in h2]


def case1_1281_grid():
    """Past the paper: Nx = 1,281. The operator accuracy from frach2's transient rule
    (Operator/Transient accuracy: eps = min(1e-6, c / (rho(A) T)), c = 3e-5 by default: 1e-6 for
    alpha = 1.1, 1.3e-7 for 1.5 and 1.1e-8 for 1.9; benchmarks/paper/case1-default-accuracy.md),
    and for alpha = 1.9 the RKC integrator (RK4's stable step shrinks as h^1.9: 1,087 steps)."""
    cases = []
    for a in ALPHAS:
        c = case1("h2", a, 1281)
        if a >= 1.9:
            del c.sets["Operator/H2/Compression tolerance"]
            c.sets["Case 1/Integrator"] = "RKC"
            c.name += "_rkc_rule"
        cases.append(c)
    return cases


def case2_transient(alpha, nx):
    """The paper's Section 5.2.1 run: explicit Euler, dt = 2.5e-3 to t = 64 (Figs. 12, 13)."""
    sets = base_sets("Case 2 transient", alpha, nx, "H2")
    sets.update({
        "Operator/H2/Compression tolerance": "1e-6",
        "Case 2 transient/Final time": "64",
        "Case 2 transient/Time step": "0.0025",
    })
    name = "case2t_h2_a%.1f_nx%d" % (alpha, nx)
    return Case(name, sets, RATE_H2_CASE2_STEP * nx * nx * 25600, history=True)


def case2_steady(alpha, nx, inverse=False):
    """The steady solve of the same problem with frach2's steady operator accuracy (Fig. 14);
    inverse=True: preconditioned by the approximate inverse with frach2's defaults (Table 4's
    sigma 1e-4; order 4, at most 10 iterations from the block-Jacobi start, stopping below a
    residual of 0.1; iterates at 1e-5), otherwise frach2's default block Jacobi."""
    sets = base_sets("Case 2 steady", alpha, nx, "H2")
    est = RATE_H2_CASE2_STEADY * nx * nx
    if inverse:
        sets["Case 2 steady/Preconditioner"] = "Approximate inverse"
        est = RATE_H2_CASE2_INVERSE * nx * nx
    # (_ainvbj: the block-Jacobi start and defaults of 2026-12-20; the resume keys on the name,
    # so runs/case2s_h2_ainv_* -- the scaled-identity runs at iterates 1e-6 -- are not reused.)
    return Case("case2s_h2%s_a%.1f_nx%d" % ("_ainvbj" if inverse else "", alpha, nx), sets, est)


def case2_grid(quick):
    nx = 41 if quick else 161
    return [case2_transient(a, nx) for a in ALPHAS] + [case2_steady(a, nx, inverse=not quick) for a in ALPHAS]


class Runner:
    def __init__(self, frach2, out, dry_run):
        self.frach2, self.out, self.dry_run = frach2, out, dry_run
        self.runs = os.path.join(out, "runs")
        os.makedirs(self.runs, exist_ok=True)

    def summary_path(self, case):
        return os.path.join(self.runs, case.name + ".json")

    def done(self, case):
        return os.path.exists(self.summary_path(case))

    def run_all(self, cases):
        todo = [c for c in cases if not self.done(c)]
        est = sum(c.estimate_s for c in todo)
        print("paper: %d cases, %d already done (resume), %d to run, estimated %s" %
              (len(cases), len(cases) - len(todo), len(todo), fmt_duration(est)), flush=True)
        if self.dry_run:
            for c in todo:
                print("  would run %-28s ~%s" % (c.name, fmt_duration(c.estimate_s)))
            return
        t_all = time.time()
        for k, c in enumerate(todo):
            t0 = time.time()
            print("paper: [%d/%d] %s (estimated %s; %s elapsed)" %
                  (k + 1, len(todo), c.name, fmt_duration(c.estimate_s), fmt_duration(time.time() - t_all)),
                  flush=True)
            self.run_one(c)
            print("paper:        done in %s" % fmt_duration(time.time() - t0), flush=True)

    def run_one(self, case):
        base = os.path.join(self.runs, case.name)
        summary = base + ".json"
        cmd = [self.frach2, "--summary", summary + ".part"]
        sets = dict(case.sets)
        sets.setdefault("Output/Profile file", base + ".profile.csv")
        sets.setdefault("Output/VTK file", "")
        sets.setdefault("Output/PNG file", "")
        if case.history:
            sets.setdefault("Case 2 transient/History file", base + ".history.csv")
        for k, v in sets.items():
            cmd += ["--set", "%s=%s" % (k, v)]
        with open(base + ".log", "w") as log:
            log.write("$ " + " ".join(shlex.quote(c) for c in cmd) + "\n")
            log.flush()
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
            # wait4: this child's own peak resident memory (the workspace column).
            _, status, usage = os.wait4(proc.pid, 0)
            proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise SystemExit("paper: %s failed (exit %d); see %s.log" % (case.name, proc.returncode, base))
        with open(summary + ".part") as f:
            js = json.load(f)
        js["peak_rss_bytes"] = usage.ru_maxrss * 1024  # Linux: kilobytes
        with open(summary + ".part", "w") as f:
            json.dump(js, f, indent=1)
        os.replace(summary + ".part", summary)  # only a finished case counts as done

    def load(self, case):
        with open(self.summary_path(case)) as f:
            return json.load(f)


def fmt_duration(s):
    if s < 90:
        return "%.0f s" % s
    if s < 5400:
        return "%.0f min" % (s / 60)
    return "%.1f h" % (s / 3600)


def write_table(path, header, rows):
    with open(path + ".csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    with open(path + ".md", "w") as f:
        f.write("| " + " | ".join(header) + " |\n")
        f.write("|" + "---|" * len(header) + "\n")
        for r in rows:
            f.write("| " + " | ".join("" if v is None else str(v) for v in r) + " |\n")
    print("paper: wrote %s.csv and .md" % os.path.relpath(path, REPO))


def git_commit():
    try:
        return subprocess.check_output(["git", "-C", REPO, "rev-parse", "--short", "HEAD"], text=True).strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"


# ---------------------------------------------------------------------------------------
# Case 1: Table 3, Fig. 10, Fig. 11


def table3(runner, cases, name="table3"):
    rows = []
    for c in cases:
        js = runner.load(c)
        op = "dense" if "_dense_" in c.name else "h2"
        nx = int(c.sets["Discretization/Nx"])
        alpha = float(c.sets["Discretization/Alpha"])
        col = 0 if op == "dense" else 1 + ALPHAS.index(alpha)
        paper = {k: PAPER_TABLE3[k].get(nx, (None,) * 4)[col] for k in PAPER_TABLE3}
        t = js["timings"]
        rows.append([alpha, nx, js["N"], op, round(t["operator_construction"], 3), round(t["time_integration"], 3),
                     round(js["memory_bytes"] / 1e9, 4), round(js["peak_rss_bytes"] / 1e9, 4),
                     "%.10g" % js["l1_error"], paper["form_s"], paper["integrate_s"], paper["workspace_GB"]])
    rows.sort(key=lambda r: (r[3] != "dense", r[0], r[1]))
    write_table(os.path.join(runner.out, name),
                ["alpha", "Nx", "N", "operator", "form s", "integrate s", "operator GB", "peak RSS GB", "L1 error",
                 "paper form s", "paper integrate s", "paper workspace GB"], rows)
    return rows


def fig11(runner, cases):
    """L1 error (21) against Nx, dense and H2, all three alpha; H2 vs dense within 1 %."""
    err = {}
    for c in cases:
        js = runner.load(c)
        op = "dense" if "_dense_" in c.name else "h2"
        err[(op, float(c.sets["Discretization/Alpha"]), int(c.sets["Discretization/Nx"]))] = js["l1_error"]
    rows, worst = [], 0.0
    for (op, a, nx), e in sorted(err.items()):
        if op != "h2":
            continue
        d = err.get(("dense", a, nx))
        rel = None if d is None else abs(e - d) / abs(d)
        if rel is not None:
            worst = max(worst, rel)
        rows.append([a, nx, "%.10g" % e, "" if d is None else "%.10g" % d, "" if rel is None else "%.2e" % rel])
    write_table(os.path.join(runner.out, "fig11"), ["alpha", "Nx", "L1 error H2", "L1 error dense",
                                                     "|H2 - dense| / dense"], rows)
    print("paper: fig11: H2 vs dense L1 error, worst relative difference %.2e (target <= 1e-2)" % worst)
    try:
        import plots
        plots.l1_error_vs_nx(err, os.path.join(runner.out, "fig11.png"))
    except ImportError as e:
        print("paper: fig11.png not drawn (%s; apt-get install python3-matplotlib)" % e)
    return worst


def fig10(runner, cases):
    """Profiles u(x, 0, t_f) of the finest H2 run per alpha against the analytic solution."""
    profiles = {}
    for c in cases:
        if "_h2_" not in c.name:
            continue
        a = float(c.sets["Discretization/Alpha"])
        nx = int(c.sets["Discretization/Nx"])
        if a not in profiles or nx > profiles[a][0]:
            profiles[a] = (nx, os.path.join(runner.runs, c.name + ".profile.csv"))
    try:
        import plots
        plots.profiles(profiles, os.path.join(runner.out, "fig10.png"),
                       "Case 1: u(x, 0, t_f), H2 (points) and the fundamental solution (line)")
    except ImportError as e:
        print("paper: fig10.png not drawn (%s; apt-get install python3-matplotlib)" % e)


# ---------------------------------------------------------------------------------------
# Checks of the quick configuration against the reference CSVs (test/reference/)


def check_case1(runner, cases, reference):
    """Dense L1 errors against case1_dense_reference.csv; H2 within 1 % of dense."""
    ref = {}  # (alpha, Nx) -> L1 error (21) of the dense RK4 dt = 0.01 solution (frach2's default integrator)
    with open(reference) as f:
        for r in csv.DictReader(f):
            if r["method"] == "RK4" and float(r["dt"]) == 0.01:
                ref[(float(r["alpha"]), int(r["Nx"]))] = float(r["eps"])
    checked, bad = 0, []
    for c in cases:
        a, nx = float(c.sets["Discretization/Alpha"]), int(c.sets["Discretization/Nx"])
        if (a, nx) not in ref:
            continue
        e = runner.load(c)["l1_error"]
        # H2 (Nx <= 81, compressed to 1e-6): within 1e-5 of the dense L1 error
        tol = 1e-6 if "_dense_" in c.name else 1e-5
        rel = abs(e - ref[(a, nx)]) / abs(ref[(a, nx)])
        checked += 1
        if not rel <= tol:
            bad.append("%s: L1 error %.10g, reference %.10g (rel. %.2e > %.0e)" % (c.name, e, ref[(a, nx)], rel, tol))
    print("paper: check: %d Case 1 runs against %s, %d off" % (checked, os.path.basename(reference), len(bad)))
    for b in bad:
        print("paper: check FAILED: " + b)
    if checked == 0:
        bad.append("no run matched a reference row")
    return not bad


def table_3d(runner, cases):
    """Case 1 in 3D: L1 error against the analytic solution and its observed order per Nx."""
    res = {}
    for c in cases:
        js = runner.load(c)
        op = "dense" if "_dense_" in c.name else "h2"
        res[(op, int(c.sets["Discretization/Nx"]))] = js
    rows = []
    for op in ("dense", "h2"):
        prev = None
        for nx in sorted(nx for (o, nx) in res if o == op):
            js = res[(op, nx)]
            e = js["l1_error"]
            order = "" if prev is None else "%.2f" % (math.log(prev[1] / e) / math.log(nx / prev[0]))
            dense = res.get(("dense", nx))
            vs = "" if op == "dense" or dense is None else "%.2e" % (abs(e - dense["l1_error"]) / dense["l1_error"])
            m = js.get("operator_details", {}).get("chebyshev_points", "") if op == "h2" else ""
            rows.append([op, nx, js["N"], m, round(js["timings"]["operator_construction"], 3),
                         round(js["timings"]["time_integration"], 3), round(js["memory_bytes"] / 1e9, 4),
                         round(js["peak_rss_bytes"] / 1e9, 4), "%.6g" % e, order, vs])
            prev = (nx, e)
    write_table(os.path.join(runner.out, "case1_3d"),
                ["operator", "Nx", "N", "m", "form s", "integrate s", "operator GB", "peak RSS GB", "L1 error (21)",
                 "observed order", "|H2 - dense| / dense"], rows)
    # Checks: H2 within 1e-6 of dense where both ran, and the error falls with Nx (each op).
    bad = []
    for (op, nx), js in res.items():
        d = res.get(("dense", nx))
        if op == "h2" and d is not None and not abs(js["l1_error"] - d["l1_error"]) <= 1e-6 * d["l1_error"]:
            bad.append("Nx = %d: H2 L1 error %.10g vs dense %.10g" % (nx, js["l1_error"], d["l1_error"]))
    for op in ("dense", "h2"):
        errs = [res[(op, nx)]["l1_error"] for nx in sorted(nx for (o, nx) in res if o == op)]
        if any(b >= a for a, b in zip(errs, errs[1:])):
            bad.append("%s: the L1 error does not fall with Nx: %s" % (op, errs))
    print("paper: 3d: %d runs, %d checks failed" % (len(res), len(bad)))
    for b in bad:
        print("paper: check FAILED: " + b)
    return not bad


# ---------------------------------------------------------------------------------------
# Case 2: Figs. 12-14


def case2_figures(runner, cases, items):
    by = {}
    for c in cases:
        by[(c.sets["Problem"], float(c.sets["Discretization/Alpha"]))] = c
    rows = []
    for a in ALPHAS:
        t = runner.load(by[("Case 2 transient", a)])
        st = runner.load(by[("Case 2 steady", a)])
        rel = abs(t["u_origin"] - st["u_origin"]) / abs(st["u_origin"])
        rows.append([a, t["N"], "%.10g" % t["u_origin"], "%.3e" % t["final_delta_u"], t["steps"],
                     round(t["timings"]["time_integration"], 2), "%.10g" % st["u_origin"], "%.2e" % rel,
                     st.get("iterations", "")])
    write_table(os.path.join(runner.out, "case2"),
                ["alpha", "N", "u(0, t=64) pseudo-transient", "delta u (25) at t = 64", "steps", "integrate s",
                 "u(0) steady", "|transient - steady| / steady", "steady CG iterations"], rows)
    try:
        import plots
    except ImportError as e:
        print("paper: Case 2 figures not drawn (%s; apt-get install python3-matplotlib)" % e)
        return
    tr = {a: (int(by[("Case 2 transient", a)].sets["Discretization/Nx"]),
              os.path.join(runner.runs, by[("Case 2 transient", a)].name)) for a in ALPHAS}
    if "fig12" in items:
        plots.histories({a: f + ".history.csv" for a, (nx, f) in tr.items()}, os.path.join(runner.out, "fig12.png"))
    if "fig13" in items:
        plots.profiles({a: (nx, f + ".profile.csv") for a, (nx, f) in tr.items()},
                       os.path.join(runner.out, "fig13.png"), "Case 2: pseudo-transient u(x, 0) at t = 64")
    if "fig14" in items:
        st = {a: os.path.join(runner.runs, by[("Case 2 steady", a)].name) + ".profile.csv" for a in ALPHAS}
        plots.transient_vs_steady({a: f + ".profile.csv" for a, (nx, f) in tr.items()}, st,
                                  os.path.join(runner.out, "fig14.png"))


def check_case2(runner, cases, reference):
    """Steady u(0) against case2_dense_summary.csv (1e-4, the steady accuracy rule); the
    pseudo-transient runs (Explicit Euler to t = 64) settled (delta u (25) <= 1e-7 at the end)
    and within 1e-2 of that steady u(0), approaching it from zero (|u(0, 64)| < |u(0)|): the
    slowest modes of -A (eigenvalues ~ 1e-6 on this domain) are still far from decayed at t = 64,
    which is the paper's Fig. 14 gap."""
    ref = {}
    with open(reference) as f:
        for r in csv.DictReader(f):
            if r["grid"] == "nodal":
                ref[(float(r["alpha"]), int(r["Nx"]))] = float(r["u_origin"])
    checked, bad = 0, []
    for c in cases:
        if c.sets["Problem"] not in ("Case 2 steady", "Case 2 transient"):
            continue
        key = (float(c.sets["Discretization/Alpha"]), int(c.sets["Discretization/Nx"]))
        if key not in ref:
            continue
        js = runner.load(c)
        u = js["u_origin"]
        rel = abs(u - ref[key]) / abs(ref[key])
        checked += 1
        if c.sets["Problem"] == "Case 2 steady":
            if not rel <= 1e-4:
                bad.append("%s: u(0) %.10g, reference %.10g (rel. %.2e > 1e-4)" % (c.name, u, ref[key], rel))
            continue
        if not rel <= 1e-2:
            bad.append("%s: u(0, t_f) %.10g, steady reference %.10g (rel. %.2e > 1e-2)" % (c.name, u, ref[key], rel))
        if not abs(u) < abs(ref[key]):
            bad.append("%s: |u(0, t_f)| = %.10g is past the steady |u(0)| = %.10g" % (c.name, abs(u), abs(ref[key])))
        if not abs(js["final_delta_u"]) <= 1e-7:
            bad.append("%s: delta u (25) at t_f = %.3e, not settled (> 1e-7)" % (c.name, js["final_delta_u"]))
    print("paper: check: %d Case 2 runs (steady and pseudo-transient) against %s, %d off" %
          (checked, os.path.basename(reference), len(bad)))
    for b in bad:
        print("paper: check FAILED: " + b)
    return checked > 0 and not bad


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("items", nargs="*", default=["all"])
    ap.add_argument("--quick", action="store_true", help="small configuration (Nx = 41, 81)")
    ap.add_argument("--out", default=os.path.join(REPO, "benchmarks", "paper"))
    ap.add_argument("--frach2", default=os.path.join(REPO, "build", "src", "frach2"))
    ap.add_argument("--dry-run", action="store_true", help="list the cases to run and their estimate, run nothing")
    ap.add_argument("--check", metavar="CSV", help="check the Case 1 runs against this case1_dense_reference.csv")
    ap.add_argument("--check-case2", metavar="CSV", help="check the steady runs against this case2_dense_summary.csv")
    ap.add_argument("--fresh", action="store_true", help="forget the finished cases of DIR/runs (no resume)")
    args = ap.parse_args()
    paper_items = ("table3", "fig10", "fig11", "fig12", "fig13", "fig14")
    known = paper_items + ("3d", "nx1281")
    items = [it for it in args.items if it != "all"]
    if "all" in args.items:
        items = list(paper_items) + [it for it in items if it not in paper_items]
    for it in items:
        if it not in known:
            ap.error("unknown item %r: expected one of %s or all" % (it, ", ".join(known)))
    if not os.access(args.frach2, os.X_OK):
        ap.error("frach2 not found at %s: build it first (README) or pass --frach2" % args.frach2)
    out = os.path.join(args.out, "quick") if args.quick and args.out == ap.get_default("out") else args.out
    if args.fresh and os.path.isdir(os.path.join(out, "runs")):
        import shutil
        shutil.rmtree(os.path.join(out, "runs"))
    runner = Runner(args.frach2, out, args.dry_run)
    print("paper: items %s, %s configuration, results in %s (commit %s)" %
          (" ".join(items), "quick" if args.quick else "full", os.path.relpath(out, os.getcwd()), git_commit()))
    ok = True
    if any(it in items for it in ("table3", "fig10", "fig11")):
        cases = case1_grid(args.quick)
        runner.run_all(cases)
        if args.dry_run:
            return 0
        if "table3" in items:
            table3(runner, cases)
        if "fig11" in items:
            ok &= fig11(runner, cases) <= 1e-2
        if "fig10" in items:
            fig10(runner, cases)
        if args.check:
            ok &= check_case1(runner, cases, args.check)
    if "3d" in items:
        cases = case1_3d_grid(args.quick)
        runner.run_all(cases)
        if not args.dry_run:
            ok &= table_3d(runner, cases)
    if "nx1281" in items:
        cases = case1_1281_grid()
        runner.run_all(cases)
        if not args.dry_run:
            table3(runner, cases, "case1_nx1281")
    case2_items = [it for it in items if it in ("fig12", "fig13", "fig14")]
    if case2_items:
        cases = case2_grid(args.quick)
        runner.run_all(cases)
        if args.dry_run:
            return 0
        case2_figures(runner, cases, case2_items)
        if args.check_case2:
            ok &= check_case2(runner, cases, args.check_case2)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
