find_library(CMOCKA_LIB cmocka REQUIRED)
add_library(vt_testutil STATIC testutil.c)
target_link_libraries(vt_testutil PUBLIC vtdyn_static ${CMOCKA_LIB} PkgConfig::CJSON PkgConfig::HWLOC PkgConfig::LIBXML2 OpenMP::OpenMP_C ${VTDYN_SUNDIALS_LIBS} ${LAPACKE_LIB} ${OPENBLAS_LIB} ${MATH_LIB})
target_include_directories(vt_testutil PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(vt_testutil PRIVATE VTDYN_CLI="$<TARGET_FILE:vtdyn_cli>")

set(VT_TESTS test_random_trees test_analytic test_reference_scenes test_scene_errors test_generate test_parallel test_loops test_urdf test_api test_simulate test_modal test_host test_dynamics test_projection test_sweep)
foreach(t ${VT_TESTS})
  add_executable(${t} ${t}.c)
  target_link_libraries(${t} PRIVATE vt_testutil)
  target_compile_definitions(${t} PRIVATE VTDYN_DATA_DIR="${VTDYN_DATA_DIR}" VTDYN_DOCS_DIR="${PROJECT_SOURCE_DIR}/docs" VTDYN_CLI="$<TARGET_FILE:vtdyn_cli>"
                             VTDYN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME ${t} COMMAND ${t})
  set_tests_properties(${t} PROPERTIES ENVIRONMENT "OMP_WAIT_POLICY=passive")
  # the thread-count matrix: the whole suite again at several default thread counts, with a tiny
  # grain so that even small trees run as many tasks (results must not change, bit for bit)
  foreach(nt 2 3 4 8)
    add_test(NAME ${t}_threads${nt} COMMAND ${t})
    set_tests_properties(${t}_threads${nt} PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=${nt};VTDYN_GRAIN=4;OMP_WAIT_POLICY=passive")
  endforeach()

  add_test(NAME ${t}_threads1 COMMAND ${t})
  set_tests_properties(${t}_threads1 PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1;VTDYN_GRAIN=4;OMP_WAIT_POLICY=passive")
endforeach()
target_include_directories(test_simulate PRIVATE ${PROJECT_SOURCE_DIR}/src) # the preconditioner's solve, an internal
target_include_directories(test_loops PRIVATE ${PROJECT_SOURCE_DIR}/src) # loop_eigen_only, to compare the two rank-deficient solves

# the command line's help, manual page and documentation against its parser: once (no threads involved)
add_executable(test_cli test_cli.c)
target_link_libraries(test_cli PRIVATE vt_testutil)
target_compile_definitions(test_cli PRIVATE VTDYN_DATA_DIR="${VTDYN_DATA_DIR}" VTDYN_DOCS_DIR="${PROJECT_SOURCE_DIR}/docs"
                           VTDYN_SOURCE_DIR="${PROJECT_SOURCE_DIR}" VTDYN_CLI="$<TARGET_FILE:vtdyn_cli>")
add_test(NAME test_cli COMMAND test_cli)
# 8 host threads, each with its own data on one model: bit-identical to the same runs one after
# another (scripts/test.sh runs it under ThreadSanitizer too)
find_package(Threads REQUIRED)
add_executable(test_host_threads test_host_threads.c)
target_link_libraries(test_host_threads PRIVATE vt_testutil Threads::Threads)
target_compile_definitions(test_host_threads PRIVATE VTDYN_DATA_DIR="${VTDYN_DATA_DIR}")
add_test(NAME test_host_threads COMMAND test_host_threads)
set_tests_properties(test_host_threads PROPERTIES ENVIRONMENT "OMP_WAIT_POLICY=passive")
# hostile inputs (entity expansion, huge files, degenerate axes, names): once, they are about the loaders
add_executable(test_hostile test_hostile.c)
target_link_libraries(test_hostile PRIVATE vt_testutil)
target_compile_definitions(test_hostile PRIVATE VTDYN_DATA_DIR="${VTDYN_DATA_DIR}")
add_test(NAME test_hostile COMMAND test_hostile)
# thread placement: default threads from the process's CPU binding, pinning only threads that fill it
add_executable(test_placement test_placement.c)
target_link_libraries(test_placement PRIVATE vt_testutil)
add_test(NAME test_placement COMMAND test_placement)

# numerical hard cases (long chains in long double): once, not in the thread matrix, which is about
# bitwise reproducibility and is covered by the programs above
# quad_ref.c instantiates the library's own precision templates once more, in __float128 (gcc's
# libquadmath, x86); where there is none, the hard cases fall back to the long-double checks
include(CheckCSourceCompiles)
set(CMAKE_REQUIRED_LIBRARIES quadmath)
check_c_source_compiles("#include <quadmath.h>
int main(void) { __float128 x = 2; return (int)sqrtq(x) - 1; }" VTDYN_HAVE_QUADMATH)
unset(CMAKE_REQUIRED_LIBRARIES)
foreach(t test_hard)
  if(VTDYN_HAVE_QUADMATH)
    add_executable(${t} ${t}.c quad_ref.c)
    target_link_libraries(${t} PRIVATE vt_testutil quadmath)
    target_include_directories(${t} PRIVATE ${PROJECT_SOURCE_DIR}/src)
    target_compile_definitions(${t} PRIVATE VTDYN_HAVE_QUADMATH=1)
  else()
    add_executable(${t} ${t}.c)
    target_link_libraries(${t} PRIVATE vt_testutil)
  endif()
  target_compile_definitions(${t} PRIVATE VTDYN_DATA_DIR="${VTDYN_DATA_DIR}" VTDYN_DOCS_DIR="${PROJECT_SOURCE_DIR}/docs" VTDYN_CLI="$<TARGET_FILE:vtdyn_cli>")
  add_test(NAME ${t} COMMAND ${t})
  set_tests_properties(${t} PROPERTIES ENVIRONMENT "OMP_WAIT_POLICY=passive")
endforeach()

# what cmake --install lays out: library, CLI, header, docs and the manual page
add_test(NAME install_tree COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_install.sh ${PROJECT_BINARY_DIR})

# The layer check (docs/design.md) on the library's compiled objects, and a test of the check itself
add_test(NAME layers COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/check_layers.sh $<TARGET_OBJECTS:vtdyn_obj>)
add_test(NAME layers_catch_upward_calls COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_layers_test.sh
         ${CMAKE_C_COMPILER} $<TARGET_OBJECTS:vtdyn_obj>)

# sweeps under mpirun (np 1, 2, 4; a killed rank; resume): where the build has MPI, not under the
# sanitizers (Open MPI's own allocations would be reported)
if(VTDYN_HAVE_MPI AND NOT VTDYN_SANITIZE)
  find_program(VTDYN_MPIRUN mpirun)
  if(VTDYN_MPIRUN)
    add_test(NAME sweep_mpi COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_sweep_mpi.sh $<TARGET_FILE:vtdyn_cli> ${VTDYN_DATA_DIR})
    set_tests_properties(sweep_mpi PROPERTIES RUN_SERIAL TRUE TIMEOUT 600)
  endif()
endif()
