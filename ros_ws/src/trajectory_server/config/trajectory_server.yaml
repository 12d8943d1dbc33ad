# trajectory_server parameter overrides (a template: it sets nothing).
#
# Every parameter, with its default, unit, range and description, is declared once,
# in code: PARAMETERS of trajectory_server/trajectory_server/trajectory_server_node.py. List them with
#   ros2 param describe /trajectory_server $(ros2 param list /trajectory_server)   (node running)
#   ros2 param dump /trajectory_server                                    (the values in use)
# Put here only what you change, e.g.
#   /**:
#     ros__parameters:
#       profile: sinusoid
# and pass it with: ros2 run trajectory_server trajectory_server --ros-args --params-file <this file>
# (an unknown name or a bad value is refused with a message naming it).
# tests/unit/test_one_default.py fails if a default of the code is repeated here.
/**:
  ros__parameters: {}
