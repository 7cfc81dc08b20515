# A clustered 2D point cloud for the operator-accuracy check (README "Accuracy", Operator/Automatic m):
#   /usr/bin/python3 make_cloud.py N SEED OUT.csv MIN_WIDTH   (12 Gaussian clusters MIN_WIDTH ... 1 wide + a background)
#   seed 2, MIN_WIDTH 1e-4: m = 10 measures 1.11e-6 at Compression tolerance 1e-6.
import numpy as np, sys
rng = np.random.default_rng(int(sys.argv[2]) if len(sys.argv) > 2 else 7)
n = int(sys.argv[1]) if len(sys.argv) > 1 else 20000
# clusters of very different widths (1e-3 ... 0.5) and sizes, plus a uniform background
centres = rng.uniform(-1, 1, size=(12, 2))
widths = np.geomspace(float(sys.argv[4]) if len(sys.argv) > 4 else 2e-3, 1.0, 12)
sizes = rng.multinomial(int(0.85 * n), np.ones(12) / 12)
pts = [rng.normal(c, w, size=(k, 2)) for c, w, k in zip(centres, widths, sizes)]
pts.append(rng.uniform(-1.5, 1.5, size=(n - sum(sizes), 2)))
P = np.vstack(pts)
P = np.unique(np.round(P, 12), axis=0)
vol = np.full(len(P), 9.0 / len(P))
with open(sys.argv[3] if len(sys.argv) > 3 else "cloud.csv", "w") as f:
    f.write("x,y,volume\n")
    for (x, y), v in zip(P, vol):
        f.write("%.15g,%.15g,%.15g\n" % (x, y, v))
print(len(P))
