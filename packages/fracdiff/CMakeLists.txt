# packages/fracdiff: kernels, particle sets, fundamental solution.  Target FracH2::fracdiff.
# (filled in by the fracdiff work)
