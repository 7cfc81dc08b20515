# Bad input cases: frach2_expect_failure(<name> <stderr regex> <frach2 arguments...>)
set(B ${FRACH2_BAD_INPUT_DIR})
frach2_expect_failure(unknown_option "unknown option \"--bogus\"" --bogus)
frach2_expect_failure(unknown_parameter_set "unknown parameter; valid names in \"Discretization/\": .*\"Alpha\""
  --set "Discretization/Alhpa=1.5")
frach2_expect_failure(unknown_parameter_xml "unknown parameter \"Discretization/Alhpa\"; valid names in \"Discretization\": .*\"Alpha\""
  ${B}/typo.xml)
frach2_expect_failure(unknown_sublist_xml "unknown parameter sublist \"Discretisation\"" ${B}/typo-sublist.xml)
frach2_expect_failure(wrong_type_xml "parameter \"Discretization/Nx\" has type double, expected int" ${B}/wrong-type.xml)
frach2_expect_failure(trailing_garbage_xml "\"Discretization/Nx\": \"12abc\" is not an int" ${B}/garbage-number.xml)
frach2_expect_failure(trailing_garbage_set "\"1.5x\" is not a double" --set "Discretization/Alpha=1.5x")
frach2_expect_failure(duplicate_key_xml "\"Discretization/Alpha\" is given twice" ${B}/duplicate.xml)
frach2_expect_failure(missing_xml "no-such-file.xml: cannot open" ${B}/no-such-file.xml)
frach2_expect_failure(malformed_xml "malformed.xml: malformed XML" ${B}/malformed.xml)
frach2_expect_failure(alpha_too_large "\"Discretization/Alpha\" = 2.5 is out of range: expected 0 < value < 2"
  --set "Discretization/Alpha=2.5")
frach2_expect_failure(alpha_zero "\"Discretization/Alpha\" = 0 is out of range" --set "Discretization/Alpha=0")
frach2_expect_failure(nx_too_small "\"Discretization/Nx\" = 1 is out of range" --set "Discretization/Nx=1")
frach2_expect_failure(bad_choice "\"Operator/Type\" = \"Sparse\" is not one of" --set "Operator/Type=Sparse")
frach2_expect_failure(dt_negative "\"Case 2 transient/Time step\" = -1 is out of range"
  --set "Problem=Case 2 transient" --set "Case 2 transient/Time step=-1")
frach2_expect_failure(dt_zero "\"Case 1/Time step\" = 0 is out of range"
  --set "Problem=Case 1 transient" --set "Case 1/Time step=0")
frach2_expect_failure(dt_unstable "Case 1/Time step = 1 is unstable for RK4: expected dt < 2.78/rho\\(A\\)"
  --set "Problem=Case 1 transient" --set "Discretization/Nx=81" --set "Case 1/Time step=1")
frach2_expect_failure(dt_not_dividing "Case 1/Time step = 0.3 does not divide the interval 1"
  --set "Problem=Case 1 transient" --set "Discretization/Nx=21" --set "Case 1/Time step=0.3")
frach2_expect_failure(tolerance_zero "\"Case 2 steady/Belos/Convergence Tolerance\" = 0 is out of range"
  --set "Case 2 steady/Belos/Convergence Tolerance=0")
frach2_expect_failure(belos_typo_set "Belos CG has no parameter \"Maximum Iteration\"; valid names:.*Maximum Iterations"
  --set "Case 2 steady/Belos/Maximum Iteration=10")
frach2_expect_failure(belos_typo_xml "Belos CG has no parameter \"Convergence Tolerence\"" ${B}/belos-typo.xml)
frach2_expect_failure(belos_unknown_solver "Solver type \"CGG\" is not a Belos solver" --set "Case 2 steady/Solver=CGG")
frach2_expect_failure(csv_nonfinite "nonfinite.csv:3:.*not finite"
  --set "Discretization/Particles=File" --set "Discretization/Particle file=${B}/nonfinite.csv")
frach2_expect_failure(csv_short_line "short-line.csv:4: expected"
  --set "Discretization/Particles=File" --set "Discretization/Particle file=${B}/short-line.csv")
frach2_expect_failure(csv_duplicate "duplicate.csv: duplicate point"
  --set "Discretization/Particles=File" --set "Discretization/Particle file=${B}/duplicate.csv")
frach2_expect_failure(csv_empty "empty.csv: no points"
  --set "Discretization/Particles=File" --set "Discretization/Particle file=${B}/empty.csv")
frach2_expect_failure(csv_missing "missing.csv"
  --set "Discretization/Particles=File" --set "Discretization/Particle file=${B}/missing.csv")
frach2_expect_failure(csv_without_file "Particles = File needs Discretization/Particle file"
  --set "Discretization/Particles=File")
frach2_expect_failure(dense_too_large "Dense operator: N = 4000000 \\(the rows of this rank\\) needs .* but only .*use Operator/Type = \"H2\""
  --set "Discretization/Nx=2000")
frach2_expect_failure(h2_rank_too_large "\"Chebyshev points per dimension\" m = 300 .*needs an estimated .*but only .* is available"
  --set "Problem=Operator check" --set "Operator/Type=H2" --set "Operator/H2/Chebyshev points per dimension=300" --set "Discretization/Nx=400")
frach2_expect_failure(h2_eta_zero "\"Operator/H2/Eta\" = 0 is out of range" --set "Operator/Type=H2" --set "Operator/H2/Eta=0")
frach2_expect_failure(h2_leaf_zero "\"Operator/H2/Leaf size\" = 0 is out of range" --set "Operator/Type=H2" --set "Operator/H2/Leaf size=0")
frach2_expect_failure(h2_min_gap_negative "\"Operator/H2/Minimum gap\" = -1 is out of range: expected value >= 0" --set "Operator/Type=H2" --set "Operator/H2/Minimum gap=-1")
frach2_expect_failure(csv_all_identical "identical|duplicate"
  --set "Discretization/Particles=File" --set "Discretization/Particle file=${B}/identical.csv" --set "Operator/Type=H2")
frach2_expect_failure(case1_alpha_below_one "R_alpha: alpha = 0.5 is outside \\(1, 2\\]"
  --set "Problem=Case 1 transient" --set "Discretization/Alpha=0.5" --set "Discretization/Nx=21")
frach2_expect_failure(case1_rkc_step_too_long "Case 1/Time step = 1 needs more than 1000 RKC stages"
  --set "Problem=Case 1 transient" --set "Discretization/Alpha=1.9" --set "Discretization/Nx=41"
  --set "Discretization/Smoothing ratio=0.001" --set "Case 1/Integrator=RKC" --set "Case 1/Time step=1")
frach2_expect_failure(compression_tolerance_negative "\"Operator/H2/Compression tolerance\" = -1 is out of range: expected 0 <= value < 1"
  --set "Operator/Type=H2" --set "Operator/H2/Compression tolerance=-1")
frach2_expect_failure(compression_tolerance_one "\"Operator/H2/Compression tolerance\" = 1 is out of range"
  --set "Operator/Type=H2" --set "Operator/H2/Compression tolerance=1")
# Files written by rank 0 alone: a failed write stops every rank (the _np2 twins, with a
# timeout, are the hang tests).
frach2_expect_failure(png_unwritable "nonexistent-dir"
  --set "Operator/Type=H2" --set "Discretization/Nx=21" --set "Operator/H2/Block structure PNG=/nonexistent-dir/x.png")
frach2_expect_failure(history_unwritable "nonexistent-dir"
  --set "Problem=Case 2 transient" --set "Discretization/Nx=11" --set "Case 2 transient/Final time=0.01"
  --set "Case 2 transient/History file=/nonexistent-dir/h.csv")
# CG needs a symmetric -A: non-uniform volumes are refused by name (GMRES is accepted).
frach2_expect_failure(cg_nonuniform_volumes "Solver = CG needs a symmetric operator.*use Case 2 steady/Solver = GMRES"
  --set "Discretization/Particles=File" --set "Discretization/Particle file=${B}/nonuniform-volumes.csv")
# The GPU asked of a frach2 without the CUDA operator library: refused by name, with the build
# that makes it; a Device library that is missing or not FracH2's names the file.  (On 2 ranks the
# refusal is the rank count's: one GPU holds the whole matrix.)
set(_one_gpu "runs the whole H2 matrix on one GPU, i.e. frach2 on one MPI rank; this run has 2")
frach2_expect_failure(execution_space_cuda
  "Operator/H2/Execution space = \"Cuda\" (needs FracH2's CUDA operator library libfrach2_cuda_operator.so.*FRACH2_BUILD_CUDA_OPERATOR=ON|${_one_gpu})"
  --set "Operator/Type=H2" --set "Discretization/Nx=21" --set "Operator/H2/Execution space=Cuda")
frach2_expect_failure(execution_space_cuda_missing_library
  "Operator/H2/Execution space = \"Cuda\" (needs FracH2's CUDA operator library.*/nonexistent/libx.so|${_one_gpu})"
  --set "Operator/Type=H2" --set "Discretization/Nx=21" --set "Operator/H2/Execution space=Cuda"
  --set "Operator/H2/Device library=/nonexistent/libx.so")
frach2_expect_failure(execution_space_cuda_not_our_library
  "Operator/H2/Execution space = \"Cuda\"(: libz.so.1 is not FracH2's CUDA operator library \\(no symbol frach2_create_device_matrix| ${_one_gpu})"
  --set "Operator/Type=H2" --set "Discretization/Nx=21" --set "Operator/H2/Execution space=Cuda"
  --set "Operator/H2/Device library=libz.so.1")
# A library of another device-matrix API, or one without the version entry point: refused by name
# before any C++ object crosses (test/fake_device_library.cpp).
frach2_expect_failure(device_library_other_api
  "Operator/H2/Execution space = \"Cuda\"(: .*libfrach2_fake_device_other_api.so speaks device-matrix API 1000 .*this program API| ${_one_gpu})"
  --set "Operator/Type=H2" --set "Discretization/Nx=21" --set "Operator/H2/Execution space=Cuda"
  "--set" "Operator/H2/Device library=$<TARGET_FILE:frach2_fake_device_other_api>")
frach2_expect_failure(device_library_no_version
  "Operator/H2/Execution space = \"Cuda\"(: .*libfrach2_fake_device_no_version.so has no frach2_device_matrix_version| ${_one_gpu})"
  --set "Operator/Type=H2" --set "Discretization/Nx=21" --set "Operator/H2/Execution space=Cuda"
  "--set" "Operator/H2/Device library=$<TARGET_FILE:frach2_fake_device_no_version>")
# (the default search must not find a library the runner's environment names)
foreach(_t execution_space_cuda execution_space_cuda_missing_library execution_space_cuda_not_our_library)
  set_tests_properties(cli_${_t} PROPERTIES ENVIRONMENT "FRACH2_DEVICE_LIBRARY=")
  if(FRACH2_ENABLE_MPI_TESTS)
    set_tests_properties(cli_${_t}_np2 PROPERTIES ENVIRONMENT "FRACH2_DEVICE_LIBRARY=")
  endif()
endforeach()
frach2_expect_failure(execution_space_unknown "\"Operator/H2/Execution space\" = \"GPU\" is not one of"
  --set "Operator/Type=H2" --set "Operator/H2/Execution space=GPU")
# The compression's weights: a name it does not know is refused with the valid ones.
frach2_expect_failure(compression_weights_unknown "\"Operator/H2/Compression weights\" = \"Gramm\" is not one of"
  --set "Operator/Type=H2" --set "Operator/H2/Compression weights=Gramm")
# Preconditioner = Automatic: its inputs, and a problem it cannot judge.
frach2_expect_failure(number_of_solves_zero "\"Case 2 steady/Number of solves\" = 0 is out of range"
  --set "Case 2 steady/Number of solves=0")
frach2_expect_failure(preconditioner_unknown "\"Case 2 steady/Preconditioner\" = \"Multigrid\" is not one of.*Automatic"
  --set "Case 2 steady/Preconditioner=Multigrid")
frach2_expect_failure(automatic_gmres "Preconditioner = Automatic cannot judge Solver = \"GMRES\""
  --set "Discretization/Nx=21" --set "Case 2 steady/Solver=GMRES")
frach2_expect_failure(automatic_chebyshev "Automatic: cannot judge an approximate inverse with Start = \"Block Jacobi\" and Polynomial = \"Chebyshev\""
  --set "Discretization/Nx=21" --set "Case 2 steady/Approximate inverse/Polynomial=Chebyshev")
# Operator/Type = FFT needs a uniform grid of equal volumes: a disk or a file of other points is
# refused naming Operator/Type and the particle set.
frach2_expect_failure(fft_disk
  "Operator/Type = FFT: the [0-9]+ points are not a full uniform grid.*; the particle set is disk grid.*Operator/Type = FFT needs a uniform grid of equal volumes \\(Discretization/Particles = Grid"
  --set "Discretization/Particles=Disk" --set "Discretization/Nx=21" --set "Operator/Type=FFT")
frach2_expect_failure(fft_nonuniform_volumes
  "Operator/Type = FFT: the volumes are not all equal.*; the particle set is particles from .*nonuniform-volumes.csv.*needs a uniform grid of equal volumes \\(Discretization/Particles = Grid"
  --set "Discretization/Particles=File" --set "Discretization/Particle file=${B}/nonuniform-volumes.csv"
  --set "Operator/Type=FFT")
# Preconditioner = Circulant needs a uniform grid of equal volumes: a disk, a file of unequal volumes.
frach2_expect_failure(circulant_disk
  "Preconditioner = Circulant: the [0-9]+ points are not a full uniform grid.*Preconditioner = Circulant needs a uniform grid of equal volumes.*Discretization/Particles = Grid"
  --set "Discretization/Particles=Disk" --set "Discretization/Nx=21" --set "Case 2 steady/Preconditioner=Circulant")
frach2_expect_failure(circulant_nonuniform_volumes
  "Preconditioner = Circulant needs a uniform grid of equal volumes, but the particle volumes are not uniform \\(V_0 = .*Discretization/Particles = Grid"
  --set "Discretization/Particles=File" --set "Discretization/Particle file=${B}/nonuniform-volumes.csv"
  --set "Case 2 steady/Preconditioner=Circulant" --set "Case 2 steady/Solver=GMRES")
frach2_expect_failure(circulant_indefinite
  "non-positive eigenvalue lambda\\([0-9, ]+\\).*try Circulant type = \"T. Chan\""
  --set "Discretization/Nx=11" --set "Case 2 steady/Preconditioner=Circulant")
