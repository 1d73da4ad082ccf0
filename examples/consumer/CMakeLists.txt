# A separate project that uses an installed vtdyn: cmake -DCMAKE_PREFIX_PATH=PREFIX
cmake_minimum_required(VERSION 3.18)
project(vtdyn_consumer LANGUAGES C)
find_package(vtdyn 0.1 REQUIRED)
add_executable(embed ../embed.c)
target_link_libraries(embed PRIVATE vtdyn::vtdyn)
add_executable(urdf_arm ../urdf_arm.c)
target_link_libraries(urdf_arm PRIVATE vtdyn::vtdyn)
