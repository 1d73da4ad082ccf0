add_executable(bench_scaling bench_scaling.c)
target_link_libraries(bench_scaling PRIVATE vtdyn_static PkgConfig::CJSON ${LAPACKE_LIB} ${OPENBLAS_LIB} ${MATH_LIB})
