# A small project that embeds the FadeLink codec from the installed package, as a user would:
#   cmake -S examples -B build/examples -DCMAKE_PREFIX_PATH=<install prefix> && cmake --build build/examples
cmake_minimum_required(VERSION 3.25)
project(fadelink_examples LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(fadelink REQUIRED)

add_executable(embed_codec embed_codec.cc)
target_link_libraries(embed_codec PRIVATE fadelink::codec)
