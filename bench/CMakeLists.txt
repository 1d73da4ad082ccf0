add_executable(bench_scaling bench_scaling.c)
target_link_libraries(bench_scaling PRIVATE vtdyn_static PkgConfig::CJSON PkgConfig::HWLOC OpenMP::OpenMP_C ${LAPACKE_LIB} ${OPENBLAS_LIB} ${MATH_LIB})
add_executable(bench_parallel bench_parallel.c)
target_link_libraries(bench_parallel PRIVATE vtdyn_static PkgConfig::CJSON PkgConfig::HWLOC OpenMP::OpenMP_C ${LAPACKE_LIB} ${OPENBLAS_LIB} ${MATH_LIB})
