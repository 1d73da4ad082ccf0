cmake_minimum_required(VERSION 3.18)
project(vtdyn VERSION 0.1.0 LANGUAGES C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(VTDYN_OPT_FLAGS "-O2" CACHE STRING "Optimisation flags of Release builds (portable by default)")
set(CMAKE_C_FLAGS_RELEASE "${VTDYN_OPT_FLAGS} -DNDEBUG")

option(VTDYN_NATIVE "Compile with -march=native (not portable)" OFF)
option(VTDYN_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(VTDYN_TESTS "Build the tests" ON)
option(VTDYN_BENCH "Build the benchmarks" ON)
option(VTDYN_FUZZ "Build the libFuzzer targets in fuzz/ (clang; instruments the whole build)" OFF)
set(VTDYN_MPI AUTO CACHE STRING "Build vtdyn_mpi and MPI sweeps in the CLI (ON, OFF, AUTO: where an MPI is found)")
option(VTDYN_MODAL "Compile the modal-body kernels (OFF: rigid bodies only, for measuring what modal support costs)" ON)
set(VTDYN_DATA_DIR "${CMAKE_CURRENT_SOURCE_DIR}/data" CACHE PATH
    "The data the tests and benchmarks read (reference scenes, URDF robots)")

find_package(PkgConfig REQUIRED)
pkg_check_modules(CJSON REQUIRED IMPORTED_TARGET libcjson)
pkg_check_modules(HWLOC REQUIRED IMPORTED_TARGET hwloc)
pkg_check_modules(LIBXML2 REQUIRED IMPORTED_TARGET libxml-2.0)
find_package(OpenMP REQUIRED COMPONENTS C)
find_library(LAPACKE_LIB lapacke REQUIRED)
find_library(OPENBLAS_LIB openblas REQUIRED)
find_library(MATH_LIB m)
set(VTDYN_SUNDIALS_LIBS)
foreach(l sundials_arkode sundials_cvode sundials_nvecserial sundials_sunmatrixdense sundials_sunlinsoldense sundials_sunlinsolspgmr sundials_sunnonlinsolfixedpoint)
  find_library(VT_${l} ${l} REQUIRED)
  list(APPEND VTDYN_SUNDIALS_LIBS ${VT_${l}})
endforeach()

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(CMAKE_C_COMPILER_ID STREQUAL "GNU")
  add_compile_options(-Wno-format-truncation)
endif()
if(NOT VTDYN_MODAL)
  add_compile_definitions(VT_NO_MODAL)
endif()
if(VTDYN_NATIVE)
  add_compile_options(-march=native)
  add_compile_definitions(VT_NATIVE)
endif()
if(VTDYN_FUZZ)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "VTDYN_FUZZ needs clang (libFuzzer): cmake -DCMAKE_C_COMPILER=clang -DVTDYN_FUZZ=ON")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
  add_compile_definitions(VT_SANITIZE)
endif()
if(VTDYN_SANITIZE)
  add_compile_definitions(VT_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

include(GNUInstallDirs)
set(VTDYN_SOURCES
  src/error.c src/strbuf.c src/namemap.c src/hw.c src/integrators.c src/joints.c src/model.c src/builder.c src/schedule.c
  src/exec.c src/data.c src/body_ops.c src/modal.c src/forces.c src/kinematics.c src/articulated.c src/loops.c
  src/forward.c src/quantities.c src/dynamics.c src/reference.c src/topology.c src/nvec.c src/integrate.c src/io/readfile.c src/io/scene.c src/io/urdf.c
  src/generate.c src/io/cases.c src/sweep.c)

add_library(vtdyn_obj OBJECT ${VTDYN_SOURCES})
target_include_directories(vtdyn_obj PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_definitions(vtdyn_obj PRIVATE VTDYN_BUILDING)
set_target_properties(vtdyn_obj PROPERTIES POSITION_INDEPENDENT_CODE ON C_VISIBILITY_PRESET hidden)
target_link_libraries(vtdyn_obj PUBLIC PkgConfig::CJSON PkgConfig::HWLOC PkgConfig::LIBXML2 OpenMP::OpenMP_C)

add_library(vtdyn SHARED $<TARGET_OBJECTS:vtdyn_obj>)
add_library(vtdyn_static STATIC $<TARGET_OBJECTS:vtdyn_obj>)
foreach(t vtdyn vtdyn_static)
  target_include_directories(${t} PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                         $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(${t} PRIVATE PkgConfig::CJSON PkgConfig::HWLOC PkgConfig::LIBXML2 OpenMP::OpenMP_C ${VTDYN_SUNDIALS_LIBS} ${LAPACKE_LIB} ${OPENBLAS_LIB} ${MATH_LIB})
endforeach()
set_target_properties(vtdyn PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
                      C_VISIBILITY_PRESET hidden)
set_target_properties(vtdyn_static PROPERTIES OUTPUT_NAME vtdyn)
set_target_properties(vtdyn PROPERTIES EXPORT_NAME vtdyn)

# MPI (docs/sweep.md): the vtdyn_mpi library for hosts, and `mpirun vtdyn sweep` in the CLI
set(VTDYN_HAVE_MPI OFF)
if(NOT VTDYN_MPI STREQUAL "OFF")
  if(VTDYN_MPI STREQUAL "ON")
    find_package(MPI REQUIRED COMPONENTS C)
  else()
    find_package(MPI QUIET COMPONENTS C)
  endif()
  if(MPI_C_FOUND)
    set(VTDYN_HAVE_MPI ON)
  endif()
endif()
if(VTDYN_HAVE_MPI)
  add_library(vtdyn_mpi SHARED src/mpi/sweep_mpi.c)
  target_include_directories(vtdyn_mpi PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                              $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(vtdyn_mpi PUBLIC vtdyn MPI::MPI_C)
  set_target_properties(vtdyn_mpi PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
  install(TARGETS vtdyn_mpi EXPORT vtdyn_mpiTargets LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
endif()
message(STATUS "vtdyn: MPI sweeps ${VTDYN_HAVE_MPI}")

add_executable(vtdyn_cli src/cli/main.c src/cli/cli_options.c src/cli/cli_info.c src/cli/cli_accel.c src/cli/cli_bench.c
               src/cli/cli_generate.c src/cli/cli_util.c src/cli/cli_demo.c src/cli/cli_simulate.c
               src/cli/cli_project.c src/cli/cli_sweep.c)
set_target_properties(vtdyn_cli PROPERTIES OUTPUT_NAME vtdyn)
if(VTDYN_HAVE_MPI)
  # the driver compiled into the CLI itself, so that it uses the CLI's one copy of the library
  target_sources(vtdyn_cli PRIVATE src/mpi/sweep_mpi.c)
  target_compile_definitions(vtdyn_cli PRIVATE VTDYN_HAVE_MPI)
  target_link_libraries(vtdyn_cli PRIVATE MPI::MPI_C)
endif()
target_link_libraries(vtdyn_cli PRIVATE vtdyn_static PkgConfig::CJSON PkgConfig::HWLOC PkgConfig::LIBXML2 OpenMP::OpenMP_C ${VTDYN_SUNDIALS_LIBS} ${LAPACKE_LIB} ${OPENBLAS_LIB} ${MATH_LIB})

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(TARGETS vtdyn EXPORT vtdynTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS vtdyn_static ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS vtdyn_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# the man page comes from the CLI's own option table (vtdyn help --man), so it cannot fall out of date
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/vtdyn.1
                   COMMAND vtdyn_cli help --man > ${CMAKE_CURRENT_BINARY_DIR}/vtdyn.1
                   DEPENDS vtdyn_cli COMMENT "Generating the man page vtdyn.1" VERBATIM)
add_custom_target(vtdyn_man ALL DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/vtdyn.1)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/vtdyn.1 DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
install(DIRECTORY docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(FILES README.md data/urdf/LICENSE.example-robot-data data/urdf/LICENSE.rbd-benchmarks
        DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(DIRECTORY include/vtdyn DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT vtdynTargets NAMESPACE vtdyn:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/vtdyn)
if(VTDYN_HAVE_MPI) # vtdyn::vtdyn_mpi, where the installed vtdyn was built with MPI
  install(EXPORT vtdyn_mpiTargets NAMESPACE vtdyn:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/vtdyn)
endif()
configure_package_config_file(cmake/vtdynConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/vtdynConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/vtdyn)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/vtdynConfigVersion.cmake
                                 COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/vtdynConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/vtdynConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/vtdyn)
# relocatable: the prefix is found from the .pc file's own place
file(RELATIVE_PATH VTDYN_PC_TO_PREFIX "/p/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/p")
configure_file(cmake/vtdyn.pc.in ${CMAKE_CURRENT_BINARY_DIR}/vtdyn.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/vtdyn.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)

if(VTDYN_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(VTDYN_BENCH)
  add_subdirectory(bench)
endif()
if(VTDYN_FUZZ)
  add_subdirectory(fuzz)
endif()
