csslam_library(estimator
  SOURCES graph_problem.cc factor_linearizer.cc initial_values.cc batch_solver.cc pseudo_ground_truth.cc
    marginalization.cc marginal_prior_cost.cc sparsification.cc symmetric_eigen.cc eigenvalue_floor.cc
    rigid_motion.cc
    joint_ground_truth.cc
  PUBLIC_DEPS csslam::datasets csslam::factors Ceres::ceres Eigen3::Eigen glog::glog
  PRIVATE_DEPS CHOLMOD::CHOLMOD)
# The device's frozen core model (summary priors and separator factors) and its Schur
# complement onto the variables newer factors touch.
target_sources(csslam_estimator PRIVATE core_condensation.cc)
# Levenberg-Marquardt over some factors plus a dense quadratic prior, assembled
# directly (the device's live solve).
target_sources(csslam_estimator PRIVATE window_solver.cc)
# Levenberg-Marquardt over a whole growing problem with its linear system's layout and
# symbolic analysis kept between solves (the server's cycle).
target_sources(csslam_estimator PRIVATE kept_system_solver.cc)
# The linear-algebra layer (internal: its headers are not installed): CHOLMOD's factor,
# the dense Cholesky, the sparse + dense-trailing block factorization, the Schur
# complements and the normal equations of factors and priors. The only code that calls
# CHOLMOD.
target_sources(csslam_estimator PRIVATE linear/sparse_cholesky.cc linear/dense_cholesky.cc
  linear/block_cholesky.cc linear/block_sparse_cholesky.cc linear/schur_complement.cc
  linear/normal_equations.cc linear/prior_term.cc linear/factor_assembly.cc
  linear/blas_threads.cc)
if(CSSLAM_LAPACK)
  target_compile_definitions(csslam_estimator PRIVATE CSSLAM_LAPACK)
  target_link_libraries(csslam_estimator PRIVATE LAPACK::LAPACK)
endif()
