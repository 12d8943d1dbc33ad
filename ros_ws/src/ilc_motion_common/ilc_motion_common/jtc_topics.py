"""Topic names of the JTC mode: the ros2_control side, JointTrajectoryController (JTC)
and joint_state_broadcaster, and jtc_learner's status (relative names, so a namespace
or remap applies; in the root namespace they are ``/joint_states`` and
``/<controller>/joint_trajectory``, the names a real ros2_control robot uses).
"""

#: sensor_msgs/JointState of every joint (joint_state_broadcaster, or jtc_sim).
JOINT_STATES = 'joint_states'

#: The inputs of jtc_learner that a ros2_control driver publishes (untagged): taken
#: without the graph key's tag when ``real_driver`` is true
#: (:mod:`ilc_motion_common.driver_inputs`).
DRIVER_INPUTS = (JOINT_STATES,)

#: ilc_interfaces/JtcLearnerStatus of jtc_learner (latched).
JTC_LEARNER_STATUS = 'ilc/jtc_learner_status'

#: Default controller name (the JTC's topic is ``<controller>/joint_trajectory``).
DEFAULT_CONTROLLER = 'joint_trajectory_controller'


def trajectory_topic(controller: str = DEFAULT_CONTROLLER) -> str:
    """``<controller>/joint_trajectory``: the JTC's trajectory_msgs/JointTrajectory input."""
    controller = controller.strip().strip('/')
    if not controller:
        raise ValueError('controller name must not be empty')
    return f'{controller}/joint_trajectory'


#: Default JTC gains of the slider joint, in effort units: p = km·Kp [N/m] and
#: d = km·Kd [N·s/m] with the lockstep graph's defaults km = 5.7 N/A, Kp = 207.8 A/m,
#: Kd = 4.1 A·s/m (ros_ws/src/slider_sim/test/test_jtc.py checks the products against those specs).
DEFAULT_GAIN_P_N_PER_M = 1184.46
DEFAULT_GAIN_D_NS_PER_M = 23.37
