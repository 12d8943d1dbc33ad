# pd_controller parameter overrides (a template: it sets nothing).
#
# Every parameter, with its default, unit, range and description, is declared once,
# in code: PARAMETERS of ilc_controller/ilc_controller/pd_controller_params.py. List them with
#   ros2 param describe /pd_controller $(ros2 param list /pd_controller)   (node running)
#   ros2 param dump /pd_controller                                    (the values in use)
# Put here only what you change, e.g.
#   /**:
#     ros__parameters:
#       kp_a_per_m: 250.0
# and pass it with: ros2 run ilc_controller pd_controller --ros-args --params-file <this file>
# (an unknown name or a bad value is refused with a message naming it).
# tests/unit/test_one_default.py fails if a default of the code is repeated here.
/**:
  ros__parameters: {}
