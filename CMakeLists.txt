## pfem-granular: particle finite element method for dense granular flow.
cmake_minimum_required(VERSION 3.13.4)

find_package(deal.II 9.4.0 REQUIRED
  HINTS ${deal.II_DIR} ${DEAL_II_DIR} $ENV{DEAL_II_DIR})

# The program needs deal.II's CGAL (remeshing), Trilinos (linear algebra) and
# UMFPACK (direct solves) interfaces; stop early with a clear message.
foreach(_feature CGAL TRILINOS UMFPACK)
  if(NOT DEAL_II_WITH_${_feature})
    message(FATAL_ERROR
      "pfem-granular needs deal.II configured with ${_feature} "
      "(DEAL_II_WITH_${_feature}=ON); this deal.II at ${DEAL_II_PATH} has it OFF.")
  endif()
endforeach()

# Release is the default and the only build CI makes.
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Debug or Release" FORCE)
endif()
deal_ii_initialize_cached_variables()
project(pfem_granular CXX)

file(GLOB PFEM_LIBRARY_SOURCES ${CMAKE_SOURCE_DIR}/source/*.cc)
list(REMOVE_ITEM PFEM_LIBRARY_SOURCES ${CMAKE_SOURCE_DIR}/source/step-pfem.cc)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)

add_library(pfem SHARED ${PFEM_LIBRARY_SOURCES})
target_link_libraries(pfem Eigen3::Eigen)
target_include_directories(pfem PUBLIC ${CMAKE_SOURCE_DIR}/include)
target_compile_options(pfem PRIVATE -Wall -Wextra)

# -march=native: the dense kernels of the factorisation use this machine's
# widest vector instructions (faster on large meshes,
# doc/benchmark_growth_native.md).
# Off by default: the test suite's reference outputs come from the portable
# build, and results differ from them by round-off.
option(PFEM_NATIVE_ARCH "Compile for the instruction set of this machine (-march=native)" OFF)
if(PFEM_NATIVE_ARCH)
  target_compile_options(pfem PUBLIC -march=native)
endif()
deal_ii_setup_target(pfem)

add_executable(step-pfem ${CMAKE_SOURCE_DIR}/source/step-pfem.cc)
target_compile_options(step-pfem PRIVATE -Wall -Wextra)
deal_ii_setup_target(step-pfem)
target_link_libraries(step-pfem pfem)

enable_testing()
add_subdirectory(tests)
