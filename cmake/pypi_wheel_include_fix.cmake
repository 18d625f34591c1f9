# Included after project() of our CMake packages (CMAKE_PROJECT_INCLUDE, set in colcon.meta).
#
# The ROS 2 Jazzy wheels on PyPI export their *__rosidl_generator_py targets with the wheel
# builder's Python and numpy include directories (/opt/python/cp311-cp311/...), which do not
# exist here, and CMake refuses imported targets with non-existent include directories.
# At the end of the directory, after every find_package() has run, point those targets at the
# Python and numpy headers that rosidl_generator_py found on this machine. On a full ROS install
# no target carries such a path and this does nothing.

function(_lfd_fix_wheel_include_dirs)
  get_directory_property(_targets DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_fixed "")
    set(_changed FALSE)
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^/opt/python/" AND NOT EXISTS "${_dir}")
        set(_changed TRUE)
      else()
        list(APPEND _fixed "${_dir}")
      endif()
    endforeach()
    if(_changed)
      list(APPEND _fixed ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
      list(REMOVE_DUPLICATES _fixed)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" CALL _lfd_fix_wheel_include_dirs)
