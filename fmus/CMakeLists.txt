# Rebuild an FMU's binary from its sources/ folder (every FMU carries its complete C sources).
#
#   cmake -S fmus -B build/cmake -DSOURCES_DIR=/path/to/unzipped/sources -DMODEL_IDENTIFIER=JointCPG
#   cmake --build build/cmake        # -> build/cmake/JointCPG.so (.dll / .dylib elsewhere)
#
# Copy the library to binaries/<platform>/ of the unzipped FMU and zip it again. cpgblocks itself
# builds with gcc directly (cpgblocks/fmi/build.py) using the same flags.
cmake_minimum_required(VERSION 3.13)
project(cpgblocks_fmu C)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

set(SOURCES_DIR "" CACHE PATH "an FMU's sources/ folder")
set(MODEL_IDENTIFIER "" CACHE STRING "the FMU's modelIdentifier (name of the library)")
if(NOT SOURCES_DIR OR NOT MODEL_IDENTIFIER)
  message(FATAL_ERROR "set -DSOURCES_DIR=<unzipped FMU>/sources and -DMODEL_IDENTIFIER=<name>")
endif()

file(GLOB FMU_SOURCES "${SOURCES_DIR}/*.c")
add_library(${MODEL_IDENTIFIER} SHARED ${FMU_SOURCES})
set_target_properties(${MODEL_IDENTIFIER} PROPERTIES
  PREFIX "" C_STANDARD 99 C_STANDARD_REQUIRED ON C_VISIBILITY_PRESET hidden)
target_include_directories(${MODEL_IDENTIFIER} PRIVATE "${SOURCES_DIR}")
if(NOT MSVC)
  target_compile_options(${MODEL_IDENTIFIER} PRIVATE -Wall -Wextra)
  target_link_libraries(${MODEL_IDENTIFIER} PRIVATE m pthread)
endif()
