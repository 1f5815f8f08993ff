cmake_minimum_required(VERSION 3.16)
project(trocar_plugin_{{lib_name}} C)
# TROCAR_SDK: the directory of trocar_plugin.h and trocar_msg.h
# (`trocar sdk path --c`); the project's own copy in include/ otherwise.
set(TROCAR_SDK "${CMAKE_CURRENT_SOURCE_DIR}/include" CACHE PATH "trocar's C headers")
add_library(trocar_plugin_{{lib_name}} SHARED {{lib_name}}.c)
set_target_properties(trocar_plugin_{{lib_name}} PROPERTIES C_STANDARD 99)
target_include_directories(trocar_plugin_{{lib_name}} PRIVATE ${TROCAR_SDK})
target_link_libraries(trocar_plugin_{{lib_name}} m)
add_executable(test_plugin test_plugin.c)
target_include_directories(test_plugin PRIVATE ${TROCAR_SDK})
target_link_libraries(test_plugin ${CMAKE_DL_LIBS} m)
enable_testing()
add_test(NAME test_plugin COMMAND test_plugin $<TARGET_FILE:trocar_plugin_{{lib_name}}>)
