# Builds the portable C core (src/) twice, float and double, into two Python
# extension modules through nanobind. scikit-build-core drives this from
# `pip install .`.
cmake_minimum_required(VERSION 3.18)
project(strapdown LANGUAGES C CXX)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_CXX_STANDARD 17)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

# Portable by default (a built wheel runs on any x86-64/arm64 CPU). A local
# build may tune for its own CPU: pip install . -Ccmake.define.SD_NATIVE=ON
option(SD_NATIVE "compile the core with -march=native" OFF)
# warnings as errors: CI only (make test with CI=true), never in a user's build
option(SD_WERROR "compile the core with -Werror" OFF)
include(CheckCCompilerFlag)
check_c_compiler_flag(-march=native SD_HAS_MARCH_NATIVE)
set(SD_ARCH_FLAGS "")
if(SD_NATIVE AND SD_HAS_MARCH_NATIVE)
  set(SD_ARCH_FLAGS -march=native)
endif()

file(GLOB SD_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/*.c)
file(GLOB SD_BIND_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/python/bind/*.cpp)

# The quaternion helpers are called on quaternions the caller has just written
# one component at a time; vectorised (one 32-byte load per operand) each such
# load waits for the scalar stores (failed store forwarding, on the EKFs'
# critical path): scalar they run ~20% faster in the filters.
set_source_files_properties(${CMAKE_SOURCE_DIR}/src/sd_quat.c PROPERTIES COMPILE_OPTIONS
  "$<$<C_COMPILER_ID:GNU>:-fno-tree-slp-vectorize>")
foreach(prec 32 64)
  add_library(sdcore${prec} STATIC ${SD_CORE_SOURCES})
  set_target_properties(sdcore${prec} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_include_directories(sdcore${prec} PUBLIC ${CMAKE_SOURCE_DIR}/src)
  # no errno from sqrt (the core never reads errno): lets it inline; small fixed loops unroll
  # GCC's default limits stop short of fully unrolling the EKFs' fixed 4x7 and
  # 7x7 loops (bench/bench_filters.py --core-dir: ekf_rw +15-30% with these raised)
  target_compile_options(sdcore${prec} PRIVATE -Wall -Wextra $<$<BOOL:${SD_WERROR}>:-Werror> -O3 -funroll-loops -fno-math-errno ${SD_ARCH_FLAGS}
    "$<$<C_COMPILER_ID:GNU>:--param=max-completely-peeled-insns=2000;--param=max-completely-peel-times=64;--param=max-unrolled-insns=2000>")
  # runtime dispatch of the long loops to an AVX2+FMA clone (sd_real.h)
  if(NOT SD_NATIVE)
    target_compile_definitions(sdcore${prec} PRIVATE SD_DISPATCH)
  endif()
  if(prec EQUAL 64)
    target_compile_definitions(sdcore${prec} PUBLIC SD_DOUBLE)
  endif()
  # NB_DOMAIN: the two precisions bind the same C++ types; keep their registries apart
  nanobind_add_module(_core${prec} NB_STATIC NB_DOMAIN sd${prec} ${SD_BIND_SOURCES})
  target_compile_definitions(_core${prec} PRIVATE SD_MODULE_NAME=_core${prec})
  target_link_libraries(_core${prec} PRIVATE sdcore${prec})
  install(TARGETS _core${prec} LIBRARY DESTINATION strapdown)
endforeach()
