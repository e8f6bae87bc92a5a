# SPDX-License-Identifier: GPL-3.0-or-later
# symfilter's MeshLab filter plugin, for one MeshLab interface (tools/meshlab-plugin.sh builds both):
#   -DMESHLAB_API=2025|2020            FilterPlugin (MeshLab 2025.07, pymeshlab) or MeshFilterInterface (2020.09)
#   -DMESHLAB_SOURCE=DIR               extracted header subset (ML_VERSION, src/common, vcglib)
#   -DMESHLAB_COMMON_LIB=FILE          the libmeshlab-common.so the plugin will run with
#   -DSYMFILTER_CATALOGUE=FILE         `symfilter filters --json --no-meshlab` output
#   -DSYMFILTER_PYTHON=FILE            the Python that has symfilter installed (default for $SYMFILTER_PYTHON)
cmake_minimum_required(VERSION 3.16)
project(symfilter_meshlab_plugin CXX)

set(MESHLAB_API 2025 CACHE STRING "2025 or 2020")
find_package(Qt5 REQUIRED COMPONENTS Core Gui Widgets OpenGL Xml)
find_package(Python3 REQUIRED COMPONENTS Interpreter)
file(STRINGS ${MESHLAB_SOURCE}/ML_VERSION MESHLAB_VERSION LIMIT_COUNT 1)
set(CMAKE_AUTOMOC ON)

set(TABLE ${CMAKE_CURRENT_BINARY_DIR}/symfilter_filter_table.h)
add_custom_command(OUTPUT ${TABLE}
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/gen_filter_table.py ${SYMFILTER_CATALOGUE} ${TABLE}
    DEPENDS ${SYMFILTER_CATALOGUE} ${CMAKE_CURRENT_SOURCE_DIR}/gen_filter_table.py
    COMMENT "Generating the filter table from symfilter's catalogue")

if(MESHLAB_API STREQUAL "2020")
    set(GLUE glue_2020.cpp glue_2020.h)
    set(CMAKE_CXX_STANDARD 14)
    set(CMAKE_CXX_EXTENSIONS ON)
    set(SCALAR float)
    set(VCG ${MESHLAB_SOURCE}/vcglib)
    set(EXTRA_INCLUDES /usr/include/eigen3)
    set(EXTRA_DEFS SYMFILTER_MESHLAB_2020)
else()
    set(GLUE glue_2025.cpp glue_2025.h)
    set(CMAKE_CXX_STANDARD 17)
    set(SCALAR double)
    set(VCG ${MESHLAB_SOURCE}/src/vcglib)
    set(EXTRA_INCLUDES ${VCG}/eigenlib)
    set(EXTRA_DEFS "")
endif()

add_library(filter_symfilter MODULE symfilter_common.cpp symfilter_common.h symfilter_params.h ${GLUE} ${TABLE})
target_include_directories(filter_symfilter PRIVATE ${CMAKE_CURRENT_BINARY_DIR} ${MESHLAB_SOURCE}/src ${VCG}
    ${EXTRA_INCLUDES})
target_compile_definitions(filter_symfilter PRIVATE MESHLAB_SCALAR=${SCALAR} MESHLAB_VERSION=${MESHLAB_VERSION} ${EXTRA_DEFS}
    SYMFILTER_PYTHON_DEFAULT="${SYMFILTER_PYTHON}")
target_link_libraries(filter_symfilter PRIVATE ${MESHLAB_COMMON_LIB} Qt5::Core Qt5::Gui Qt5::Widgets Qt5::OpenGL Qt5::Xml)
target_link_options(filter_symfilter PRIVATE -Wl,--no-undefined)
set_target_properties(filter_symfilter PROPERTIES PREFIX "lib")
