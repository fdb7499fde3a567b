# Workaround for a defect of the ROS 2 Jazzy wheels on PyPI (ros-jazzy-*).
#
# The exported CMake targets <pkg>::<pkg>__rosidl_generator_py of the prebuilt
# interface packages (std_msgs, builtin_interfaces, ...) hard-code the include
# directories of the interpreter the wheels were built with, e.g.
#   /opt/python/cp311-cp311/include/python3.11
#   /opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include
# Linking against them makes generation fail with
#   Imported target "std_msgs::std_msgs__rosidl_generator_py" includes
#   non-existent path "/opt/python/cp311-cp311/include/python3.11"
#
# This file is NOT referenced from the packages' CMakeLists.txt (msgs_schema/
# brake_squeal_msgs/ and the upstream copy msgs_schema/audio_common_msgs/ stay
# plain ament_cmake packages that colcon builds in a regular ROS 2 workspace). It
# is injected into each package's configure by scripts/build_msgs with
#   -DCMAKE_PROJECT_INCLUDE=<this file>
# and, at the end of configuring the top-level directory (cmake_language(DEFER)),
# rewrites those paths of every imported target to the include dir of the
# interpreter in use (sysconfig) and numpy.get_include(). The wheels are not
# modified.

cmake_minimum_required(VERSION 3.21)  # DEFER (3.19), IMPORTED_TARGETS (3.21)

# CMAKE_PROJECT_INCLUDE runs after every project() call: register only once.
get_property(_bsm_fix_registered GLOBAL PROPERTY BSM_FIX_WHEEL_INCLUDES_REGISTERED)
if(_bsm_fix_registered)
  return()
endif()
set_property(GLOBAL PROPERTY BSM_FIX_WHEEL_INCLUDES_REGISTERED TRUE)
unset(_bsm_fix_registered)

# Prefix of the build interpreter baked into the wheels (manylinux layout).
set(BSM_WHEEL_PYTHON_PREFIX_REGEX "^/opt/python/cp[0-9]+-cp[0-9]+[a-z]*/")

function(_bsm_collect_imported_targets dir out_var)
  get_property(_targets DIRECTORY "${dir}" PROPERTY IMPORTED_TARGETS)
  get_property(_subdirs DIRECTORY "${dir}" PROPERTY SUBDIRECTORIES)
  foreach(_sub IN LISTS _subdirs)
    _bsm_collect_imported_targets("${_sub}" _sub_targets)
    list(APPEND _targets ${_sub_targets})
  endforeach()
  set(${out_var} ${_targets} PARENT_SCOPE)
endfunction()

function(_bsm_fix_wheel_includes)
  if(DEFINED Python3_EXECUTABLE)
    set(_py "${Python3_EXECUTABLE}")
  elseif(DEFINED PYTHON_EXECUTABLE)
    set(_py "${PYTHON_EXECUTABLE}")
  else()
    message(FATAL_ERROR "fix_wheel_includes: no Python3_EXECUTABLE to query")
  endif()

  execute_process(
    COMMAND "${_py}" -c "import sysconfig; print(sysconfig.get_paths()['include'])"
    OUTPUT_VARIABLE _py_inc OUTPUT_STRIP_TRAILING_WHITESPACE
    RESULT_VARIABLE _rc)
  if(NOT _rc EQUAL 0 OR NOT IS_DIRECTORY "${_py_inc}")
    message(FATAL_ERROR "fix_wheel_includes: cannot get the Python include dir from ${_py} (got '${_py_inc}')")
  endif()
  execute_process(
    COMMAND "${_py}" -c "import numpy; print(numpy.get_include())"
    OUTPUT_VARIABLE _np_inc OUTPUT_STRIP_TRAILING_WHITESPACE
    RESULT_VARIABLE _rc)
  if(NOT _rc EQUAL 0 OR NOT IS_DIRECTORY "${_np_inc}")
    message(FATAL_ERROR "fix_wheel_includes: cannot get numpy.get_include() from ${_py} (got '${_np_inc}')")
  endif()

  _bsm_collect_imported_targets("${CMAKE_SOURCE_DIR}" _targets)
  list(REMOVE_DUPLICATES _targets)
  set(_fixed "")
  foreach(_tgt IN LISTS _targets)
    foreach(_prop INTERFACE_INCLUDE_DIRECTORIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES)
      get_target_property(_dirs ${_tgt} ${_prop})
      if(NOT _dirs)
        continue()
      endif()
      set(_new "")
      set(_changed FALSE)
      foreach(_d IN LISTS _dirs)
        if(_d MATCHES "${BSM_WHEEL_PYTHON_PREFIX_REGEX}" AND NOT EXISTS "${_d}")
          set(_changed TRUE)
          if(_d MATCHES "/numpy/")
            list(APPEND _new "${_np_inc}")
          else()
            list(APPEND _new "${_py_inc}")
          endif()
        else()
          list(APPEND _new "${_d}")
        endif()
      endforeach()
      if(_changed)
        list(REMOVE_DUPLICATES _new)
        set_target_properties(${_tgt} PROPERTIES ${_prop} "${_new}")
        list(APPEND _fixed "${_tgt}")
      endif()
    endforeach()
  endforeach()
  list(REMOVE_DUPLICATES _fixed)
  list(LENGTH _fixed _n)
  string(REPLACE ";" ", " _fixed_text "${_fixed}")
  message(STATUS "fix_wheel_includes: rewrote Python/numpy include dirs of ${_n} imported target(s): ${_fixed_text}")
  message(STATUS "fix_wheel_includes:   -> ${_py_inc};${_np_inc}")
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL _bsm_fix_wheel_includes)
