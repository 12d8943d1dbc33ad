"""Topic names of the ilc-motion graph (relative, so a namespace or remap applies)."""

TRIAL_START = 'trial/start'
REFERENCE = 'reference'
SLIDER_STATE = 'slider/state'
SLIDER_COMMAND = 'slider/command'
CLOCK = 'clock'
TRIAL_DATA = 'ilc/trial_data'
FEEDFORWARD = 'ilc/feedforward'
LEARNER_STATUS = 'ilc/learner_status'
#: Command timing of a wall-clock trial (slider_sim, latched ilc_interfaces/CommandTiming).
COMMAND_TIMING = 'slider/command_timing'
#: LFFC parameters (a_m, b_m, c_m, d_m) during an LFFC trial (pd_controller, latched).
LFFC_PARAMETERS = 'lffc/parameters'
#: The composed host's own stream samples (state, command), batched for the bag
#: recorder (record_tap, latched ilc_interfaces/SampleBatch; ilc_motion_common.sample_batch).
RECORDED_SAMPLES = 'recorder/samples'
#: ROS diagnostics (absolute, the convention): the controller's per-trial lockstep health.
DIAGNOSTICS = '/diagnostics'

#: Joint name in the reference and the state (the default joint_names: one joint).
SLIDER_JOINT = 'slider'


def motor_name(joint: str) -> str:
    """The name a command on ``slider/command`` gives joint ``joint``'s motor."""
    return f'{joint}_motor'


#: The default joint's motor.
MOTOR_JOINT = motor_name(SLIDER_JOINT)
