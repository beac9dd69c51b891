# A C++ robot-controller-style consumer of the installed gbec package.
cmake_minimum_required(VERSION 3.18)
project(gbec_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(gbec 0.1 CONFIG REQUIRED)
add_executable(gbec_consumer main.cpp)
target_link_libraries(gbec_consumer PRIVATE gbec::gbec)
