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
set(VTDYN_SHARED_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../shared" CACHE PATH
    "The shared/ folder (spec, reference data, URDF models)")

find_package(PkgConfig REQUIRED)
pkg_check_modules(CJSON REQUIRED IMPORTED_TARGET libcjson)
pkg_check_modules(HWLOC REQUIRED IMPORTED_TARGET hwloc)
find_package(OpenMP REQUIRED COMPONENTS C)
find_library(LAPACKE_LIB lapacke REQUIRED)
find_library(OPENBLAS_LIB openblas REQUIRED)
find_library(MATH_LIB m)

add_compile_options(-Wall -Wextra -Wno-unused-parameter -Wno-format-truncation)
if(VTDYN_NATIVE)
  add_compile_options(-march=native)
endif()
if(VTDYN_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

set(VTDYN_SOURCES
  src/error.c src/joints.c src/builder.c src/topology.c src/passes.c src/data.c
  src/reference.c src/loops.c src/parallel.c src/io/scene.c src/generate.c)

add_library(vtdyn_obj OBJECT ${VTDYN_SOURCES})
target_include_directories(vtdyn_obj PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_definitions(vtdyn_obj PRIVATE VTDYN_BUILDING)
set_target_properties(vtdyn_obj PROPERTIES POSITION_INDEPENDENT_CODE ON C_VISIBILITY_PRESET hidden)
target_link_libraries(vtdyn_obj PUBLIC PkgConfig::CJSON PkgConfig::HWLOC OpenMP::OpenMP_C)

add_library(vtdyn SHARED $<TARGET_OBJECTS:vtdyn_obj>)
add_library(vtdyn_static STATIC $<TARGET_OBJECTS:vtdyn_obj>)
foreach(t vtdyn vtdyn_static)
  target_include_directories(${t} PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                         $<INSTALL_INTERFACE:include>)
  target_link_libraries(${t} PRIVATE PkgConfig::CJSON PkgConfig::HWLOC OpenMP::OpenMP_C ${LAPACKE_LIB} ${OPENBLAS_LIB} ${MATH_LIB})
endforeach()
set_target_properties(vtdyn PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
                      C_VISIBILITY_PRESET hidden)
set_target_properties(vtdyn_static PROPERTIES OUTPUT_NAME vtdyn)

add_executable(vtdyn_cli src/cli/main.c src/cli/cli_info.c src/cli/cli_accel.c src/cli/cli_bench.c
               src/cli/cli_generate.c src/cli/cli_util.c src/cli/cli_demo.c)
set_target_properties(vtdyn_cli PROPERTIES OUTPUT_NAME vtdyn)
target_link_libraries(vtdyn_cli PRIVATE vtdyn_static PkgConfig::CJSON PkgConfig::HWLOC OpenMP::OpenMP_C ${LAPACKE_LIB} ${OPENBLAS_LIB} ${MATH_LIB})

install(TARGETS vtdyn vtdyn_static vtdyn_cli)
install(DIRECTORY include/vtdyn DESTINATION include)

if(VTDYN_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(VTDYN_BENCH)
  add_subdirectory(bench)
endif()
