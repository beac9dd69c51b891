# A parent project that embeds gbec with add_subdirectory (run by the ctest
# cpp_subdirectory_consumer): it must get the library target gbec::gbec and nothing else, so
# gbec's tests, benchmarks and Python extension must default to off here.
cmake_minimum_required(VERSION 3.18)
project(gbec_subdirectory_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT GBEC_SOURCE_DIR)
  message(FATAL_ERROR "pass -DGBEC_SOURCE_DIR=<gbec checkout>")
endif()
add_subdirectory(${GBEC_SOURCE_DIR} gbec)

foreach(option GBEC_BUILD_TESTS GBEC_BUILD_BENCHMARKS GBEC_BUILD_PYTHON GBEC_SANITIZE)
  if(${option})
    message(FATAL_ERROR "${option} is ON in a project that embeds gbec by add_subdirectory; it must default to OFF")
  endif()
endforeach()
foreach(target test_registration test_calibration bench_core _core)
  if(TARGET ${target})
    message(FATAL_ERROR "embedding gbec by add_subdirectory defined its target '${target}'")
  endif()
endforeach()
if(NOT TARGET gbec::gbec)
  message(FATAL_ERROR "add_subdirectory(gbec) did not define gbec::gbec")
endif()

# The executable's link line is computed when this project is generated, so a `::` name in gbec's
# link interface (Ceres::ceres, Eigen3::Eigen) that does not resolve to a target fails the
# configure step (policy CMP0028). The test then compiles the consumer's source as an object library with gbec's
# usage requirements (include directories, Eigen, C++17) and does not build the library a third
# time: the main build compiled and linked it, and cpp_consumer_example links and runs this same
# main.cpp against the installed package.
add_executable(gbec_consumer ${GBEC_SOURCE_DIR}/examples/cpp_consumer/main.cpp)
target_link_libraries(gbec_consumer PRIVATE gbec::gbec)
add_library(gbec_consumer_object OBJECT ${GBEC_SOURCE_DIR}/examples/cpp_consumer/main.cpp)
target_link_libraries(gbec_consumer_object PRIVATE gbec::gbec)
