# libFuzzer targets (clang: -DCMAKE_C_COMPILER=clang -DVTDYN_FUZZ=ON; scripts/fuzz.sh does it).
# The whole build is instrumented (the top CMakeLists adds -fsanitize=fuzzer-no-link,address,undefined),
# the targets link libFuzzer's main.
set(VT_FUZZ_LIBS vtdyn_static PkgConfig::CJSON PkgConfig::HWLOC PkgConfig::LIBXML2 OpenMP::OpenMP_C
    ${VTDYN_SUNDIALS_LIBS} ${LAPACKE_LIB} ${OPENBLAS_LIB} ${MATH_LIB})
foreach(t scene urdf state)
  add_executable(fuzz_${t} fuzz_${t}.c)
  target_link_libraries(fuzz_${t} PRIVATE ${VT_FUZZ_LIBS})
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
endforeach()
add_executable(fuzz_cli fuzz_cli.c ../src/cli/cli_options.c ../src/cli/cli_util.c)
target_link_libraries(fuzz_cli PRIVATE ${VT_FUZZ_LIBS})
target_link_options(fuzz_cli PRIVATE -fsanitize=fuzzer)
