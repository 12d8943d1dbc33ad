# slider_sim parameter overrides (a template: it sets nothing).
#
# Every parameter, with its default, unit, range and description, is declared once,
# in code: PARAMETERS of slider_sim/slider_sim/slider_sim_node.py. List them with
#   ros2 param describe /slider_sim $(ros2 param list /slider_sim)   (node running)
#   ros2 param dump /slider_sim                                    (the values in use)
# Put here only what you change, e.g.
#   /**:
#     ros__parameters:
#       mass_kg: 0.39
# and pass it with: ros2 run slider_sim slider_sim --ros-args --params-file <this file>
# (an unknown name or a bad value is refused with a message naming it).
# tests/unit/test_one_default.py fails if a default of the code is repeated here.
/**:
  ros__parameters: {}
