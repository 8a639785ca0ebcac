# nav2_msgs with NavigateToPose only: what the policy node sends its goals as.
# On a robot with Nav2, use Nav2's own nav2_msgs instead; this builds the same
# action type where Nav2 is not installed (tests, simulation, the ros-* wheels).
cmake_minimum_required(VERSION 3.20)
project(nav2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development)

# The ros-* wheels export their *__rosidl_generator_py targets with the include folder
# of the machine that built them (/opt/python/cp311-cp311/include/python3.11), which
# does not exist here: point every such target at this Python's headers.
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _imported)
  get_target_property(_includes ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_includes AND "${_includes}" MATCHES "/opt/python/")
    list(FILTER _includes EXCLUDE REGEX "^/opt/python/")
    list(APPEND _includes ${Python3_INCLUDE_DIRS})
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_includes}")
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/NavigateToPose.action"
  DEPENDENCIES builtin_interfaces geometry_msgs action_msgs
)

ament_package()
