# oacfw's C++ SDK: the header-only library oacfw::remote and its example controller.
#   cmake -S sdk/cpp -B build && cmake --build build    ->  build/dls_damper
cmake_minimum_required(VERSION 3.16)
project(oacfw_remote_sdk CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(nlohmann_json 3 REQUIRED)   # Debian: nlohmann-json3-dev
find_package(Threads REQUIRED)
add_library(oacfw_remote INTERFACE)
add_library(oacfw::remote ALIAS oacfw_remote)
target_include_directories(oacfw_remote INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(oacfw_remote INTERFACE nlohmann_json::nlohmann_json Threads::Threads)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)  # Debian: libeigen3-dev
add_executable(dls_damper examples/dls_damper/main.cpp)
target_link_libraries(dls_damper PRIVATE oacfw::remote Eigen3::Eigen)
# the law is compared with its Python statement to 1e-12: no fused multiply-adds, no
# reassociation (the defaults of -O2 on x86-64; said here so no flag changes it)
target_compile_options(dls_damper PRIVATE -O2 -ffp-contract=off -Wall -Wextra)
