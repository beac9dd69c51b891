cmake_minimum_required(VERSION 3.18)
# The one place the version is written: pyproject.toml reads it from here (regex provider),
# gbec/version.hpp and gbec.__version__ are generated from it.
project(gbec VERSION 0.1.0 LANGUAGES CXX)

## Options ##
# Tests and benchmarks default to on only when gbec is the top-level project, not when a parent
# project pulls it in with add_subdirectory/FetchContent (small_gicp's convention).
# PROJECT_IS_TOP_LEVEL exists from CMake 3.21; older versions compare the source directories.
if(NOT DEFINED PROJECT_IS_TOP_LEVEL)
  if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
    set(PROJECT_IS_TOP_LEVEL ON)
  else()
    set(PROJECT_IS_TOP_LEVEL OFF)
  endif()
endif()
# Under scikit-build-core (pip install .) only the extension is wanted unless asked for: `make test`
# passes -DGBEC_BUILD_TESTS=ON so its one build directory serves the tests too.
if(SKBUILD)
  set(GBEC_DEV_DEFAULT OFF)
else()
  set(GBEC_DEV_DEFAULT ${PROJECT_IS_TOP_LEVEL})
endif()
option(GBEC_BUILD_TESTS "Build the GoogleTest suite and the consumer-example test" ${GBEC_DEV_DEFAULT})
option(GBEC_BUILD_BENCHMARKS "Build the C++ halves of the benchmarks in bench/" ${GBEC_DEV_DEFAULT})
option(GBEC_BUILD_PYTHON "Build the pybind11 extension gbec._core" OFF)
option(GBEC_WERROR "Treat compiler warnings as errors (for CI)" OFF)
# AddressSanitizer + UndefinedBehaviorSanitizer on every gbec target (the library, the tests and
# the consumer tests they build); `make test-sanitize` builds the tests with it in build/sanitize.
option(GBEC_SANITIZE "Build with -fsanitize=address,undefined -fno-sanitize-recover=undefined" OFF)
if(SKBUILD)
  set(GBEC_BUILD_PYTHON ON)
endif()

# Release by default, when gbec is the top-level project only: an embedding project's build type
# (even an empty one) is its own.
if(PROJECT_IS_TOP_LEVEL AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(CompilerOptions)
gbec_set_sanitizers()
# Before the first use of CMAKE_INSTALL_INCLUDEDIR (the library's install interface below).
include(GNUInstallDirs)

## Dependencies ##
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres 2.0 REQUIRED)
# std::thread (the all-pairs sums of AX = XB run on all cores).
find_package(Threads REQUIRED)

## Build ##
configure_file(cmake/version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/include/gbec/version.hpp @ONLY)

# One source file per paper concept; new concepts are picked up without editing this file.
file(GLOB GBEC_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/src/*.cpp)
add_library(gbec STATIC ${GBEC_SOURCES})
add_library(gbec::gbec ALIAS gbec)
# Hidden visibility: linked into a shared object (the Python extension, a robot controller's
# plugin), the library's calls to its own functions and to its Eigen instantiations are direct
# instead of through the PLT, and it exports nothing by accident (errors.hpp keeps the exception
# types visible). A static library linked into an executable is not affected.
set_target_properties(gbec PROPERTIES POSITION_INDEPENDENT_CODE ON
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
target_include_directories(gbec PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(gbec PUBLIC Eigen3::Eigen PRIVATE Ceres::ceres Threads::Threads)
gbec_set_warnings(gbec)

## Python ##
if(GBEC_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB GBEC_BINDINGS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/bindings/*.cpp)
  pybind11_add_module(_core MODULE ${GBEC_BINDINGS})
  # _calibrate_stage_times (a benchmark hook) reads cpp/src/calibration_detail.hpp.
  target_include_directories(_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp/src)
  target_link_libraries(_core PRIVATE gbec)
  gbec_set_warnings(_core)
  install(TARGETS _core LIBRARY DESTINATION gbec COMPONENT python)
endif()

## Test ##
if(GBEC_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  file(GLOB GBEC_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/cpp/test_*.cpp)
  foreach(test_source ${GBEC_TEST_SOURCES})
    get_filename_component(test_name ${test_source} NAME_WE)
    add_executable(${test_name} ${test_source})
    # cpp/src too: test_csv_scan tests an internal of the library (the readers' fast path).
    target_include_directories(${test_name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/tests/cpp ${CMAKE_CURRENT_SOURCE_DIR}/cpp/src)
    # Ceres too: some tests cross-check against ceres::Covariance directly.
    target_link_libraries(${test_name} PRIVATE gbec Ceres::ceres GTest::gtest_main)
    gbec_set_warnings(${test_name})
    gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60)
  endforeach()

  # Install into a temporary prefix, then configure, build and run examples/cpp_consumer
  # against it with find_package(gbec CONFIG): proves the exported package works.
  add_test(NAME cpp_consumer_example
    COMMAND ${CMAKE_COMMAND}
      -DGBEC_BINARY_DIR=${CMAKE_BINARY_DIR}
      -DGBEC_SOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}
      -DGBEC_GENERATOR=${CMAKE_GENERATOR}
      "-DGBEC_BUILD_TYPE=${CMAKE_BUILD_TYPE}"
      "-DGBEC_CONSUMER_FLAGS=${GBEC_SANITIZE_FLAGS_STRING}"
      -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/TestConsumer.cmake)
  set_tests_properties(cpp_consumer_example PROPERTIES TIMEOUT 600)
  # A parent project that embeds gbec with add_subdirectory gets the library only: the configure
  # step fails if gbec's tests, benchmarks or extension were switched on there. It compiles the
  # library once more (at -O0, the quickest to compile), so the sanitizer build, which checks
  # memory rather than the CMake structure, leaves it out.
  if(NOT GBEC_SANITIZE)
    add_test(NAME cpp_subdirectory_consumer
      COMMAND ${CMAKE_COMMAND}
        -DGBEC_BINARY_DIR=${CMAKE_BINARY_DIR}
        -DGBEC_SOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}
        -DGBEC_GENERATOR=${CMAKE_GENERATOR}
        -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/TestSubdirectoryConsumer.cmake)
    set_tests_properties(cpp_subdirectory_consumer PROPERTIES TIMEOUT 900)
  endif()
endif()

## Bench ##
if(GBEC_BUILD_BENCHMARKS)
  # C++ halves of the benchmarks in bench/ (run by their Python drivers; never by ctest).
  file(GLOB GBEC_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_*.cpp)
  foreach(bench_source ${GBEC_BENCH_SOURCES})
    get_filename_component(bench_name ${bench_source} NAME_WE)
    add_executable(${bench_name} ${bench_source})
    # The benchmarks time internal stages too (cpp/src/calibration_detail.hpp).
    target_include_directories(${bench_name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp/src)
    target_link_libraries(${bench_name} PRIVATE gbec)
    gbec_set_warnings(${bench_name})
  endforeach()
endif()

## Install ##
include(CMakePackageConfigHelpers)
install(TARGETS gbec EXPORT gbec-targets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT devel
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY cpp/include/gbec DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT devel)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/include/gbec/version.hpp
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/gbec COMPONENT devel)
install(EXPORT gbec-targets NAMESPACE gbec:: FILE gbec-targets.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/gbec COMPONENT devel)
configure_package_config_file(cmake/gbec-config.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/gbec-config.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/gbec)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/gbec-config-version.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/gbec-config.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/gbec-config-version.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/gbec COMPONENT devel)
