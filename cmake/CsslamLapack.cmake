# csslam_find_lapack(): LAPACK for estimator/dense_cholesky and symmetric_eigen, after
# find_package(Ceres). OpenBLAS (Debian's libopenblas-pthread-dev) when there is one,
# else any LAPACK. With OpenBLAS, Ceres::ceres links it in place of the BLAS and LAPACK
# it lists. Why: Debian's static Ceres lists ATLAS' libf77blas and libatlas, which the
# executables then loaded first, so every BLAS call (CHOLMOD's, and those inside
# LAPACK's routines) bound to ATLAS' generic kernels; Ceres calls only the standard
# BLAS and LAPACK (bench/RESULTS.md, "tenth round").
macro(csslam_find_lapack)
  set(BLA_VENDOR OpenBLAS)
  find_package(LAPACK QUIET)
  if(LAPACK_FOUND)
    get_target_property(_csslam_ceres_links Ceres::ceres INTERFACE_LINK_LIBRARIES)
    list(FILTER _csslam_ceres_links EXCLUDE REGEX "/lib(f77blas|atlas|blas|lapack)\\.so$")
    list(APPEND _csslam_ceres_links LAPACK::LAPACK)
    set_target_properties(Ceres::ceres PROPERTIES
      INTERFACE_LINK_LIBRARIES "${_csslam_ceres_links}")
  else()
    unset(BLA_VENDOR)
    find_package(LAPACK REQUIRED)
  endif()
endmacro()
