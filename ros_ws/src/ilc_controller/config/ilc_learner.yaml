# ilc_learner parameter overrides (a template: it sets nothing).
#
# Every parameter, with its default, unit, range and description, is declared once,
# in code: PARAMETERS of ilc_controller/ilc_controller/learner_params.py. List them with
#   ros2 param describe /ilc_learner $(ros2 param list /ilc_learner)   (node running)
#   ros2 param dump /ilc_learner                                    (the values in use)
# Put here only what you change, e.g.
#   /**:
#     ros__parameters:
#       kp: 0.8
# and pass it with: ros2 run ilc_controller ilc_learner --ros-args --params-file <this file>
# (an unknown name or a bad value is refused with a message naming it).
# tests/unit/test_one_default.py fails if a default of the code is repeated here.
/**:
  ros__parameters: {}
