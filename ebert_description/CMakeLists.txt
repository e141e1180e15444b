# ebert_description: the URDF generated at build time from config/robot.yaml (the one source
# of truth; the joint position limits from config/bridge.yaml) by ebert_control.model.urdf, installed to share/ebert_description/urdf/ebert.urdf.
# urdf/ebert.urdf in the source tree is the same text, checked in for readers and kept equal
# to the generator's output by the test suite.
cmake_minimum_required(VERSION 3.8)
project(ebert_description NONE)

find_package(ament_cmake REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter)

get_filename_component(REPO "${CMAKE_CURRENT_SOURCE_DIR}/.." ABSOLUTE)
set(URDF "${CMAKE_CURRENT_BINARY_DIR}/urdf/ebert.urdf")
file(GLOB GENERATOR_SOURCES "${REPO}/ebert_control/*.py" "${REPO}/ebert_control/model/*.py")
add_custom_command(
  OUTPUT "${URDF}"
  COMMAND ${CMAKE_COMMAND} -E env "PYTHONPATH=${REPO}"
          "${Python3_EXECUTABLE}" -m ebert_control.model.urdf --robot "${REPO}/config/robot.yaml" --output "${URDF}"
  DEPENDS "${REPO}/config/robot.yaml" "${REPO}/config/bridge.yaml" ${GENERATOR_SOURCES}
  COMMENT "Generating the URDF from config/robot.yaml and config/bridge.yaml"
  VERBATIM)
add_custom_target(ebert_urdf ALL DEPENDS "${URDF}")

install(FILES "${URDF}" DESTINATION share/${PROJECT_NAME}/urdf)
install(DIRECTORY launch DESTINATION share/${PROJECT_NAME})

ament_package()
