# Workarounds for building vpr_msgs against ROS 2 Jazzy installed from PyPI wheels into a venv.
# Not part of the package: tools/bootstrap passes it as -DCMAKE_PROJECT_INCLUDE=<this file>.
# A normal ROS 2 install (apt + colcon) needs none of it.
#
# The wheels' exported *_rosidl_generator_py targets name the include directory of the machine that
# built them (/opt/python/cp311-cp311/include/python3.11). At the end of configuration, replace such
# paths with this interpreter's Python and NumPy include directories.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)

function(vpr_fix_wheel_include_dirs)
  get_property(imported DIRECTORY "${CMAKE_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  foreach(target IN LISTS imported)
    get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
    if(dirs AND "${dirs}" MATCHES "/opt/python/")
      list(FILTER dirs EXCLUDE REGEX "^/opt/python/")
      list(APPEND dirs ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
      set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${dirs}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL vpr_fix_wheel_include_dirs)
