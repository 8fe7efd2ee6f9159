# Injected with -DCMAKE_PROJECT_INCLUDE=... when building ROS interface packages
# against the ROS 2 Jazzy PyPI wheels (never needed on a real ROS install).
#
# The wheels' exported `<pkg>__rosidl_generator_py` targets carry the include
# directories of the machine that built the wheels (/opt/python/cp311-cp311/...
# and its numpy). CMake refuses imported targets with non-existent include
# directories at generate time, so at the end of configure we map those paths
# to this interpreter's Python and NumPy include directories.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)

function(ctramp_fix_wheel_include_dirs)
  get_directory_property(_targets DIRECTORY "${CMAKE_SOURCE_DIR}" IMPORTED_TARGETS)
  foreach(_t IN LISTS _targets)
    get_target_property(_dirs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_fixed "")
    set(_changed FALSE)
    foreach(_d IN LISTS _dirs)
      if(_d MATCHES "^/opt/python/")
        set(_changed TRUE)
        if(_d MATCHES "numpy")
          list(APPEND _fixed ${Python3_NumPy_INCLUDE_DIRS})
        else()
          list(APPEND _fixed ${Python3_INCLUDE_DIRS})
        endif()
      else()
        list(APPEND _fixed "${_d}")
      endif()
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _fixed)
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL ctramp_fix_wheel_include_dirs)
