# Robustness study (scripts/robustness_study.py; not an experiment file, which are the
# scripts/config/*.yaml): the learning laws, designed on this nominal model, analysed on
# 200 perturbed copies of it.
#
# Plant: the DC-motor position model of the University of Michigan "Control Tutorials
# for MATLAB and Simulink" (Motor Position: System Modeling), armature voltage [V] →
# shaft angle [rad]:
#   theta/V = K / (s ((J s + b)(L s + R) + K^2)),
#   J = 3.2284e-6 kg m^2, b = 3.5077e-6 N m s, K = 0.0274 N m/A (= V s/rad),
#   R = 4 ohm, L = 2.75e-6 H.
# Controller: PD with a first-order derivative filter, C = (Kd s + Kp)/(Tf s + 1) with
# Kp = 5 V/rad, Kd = 0.1 V s/rad, Tf = 1 ms (closed-loop poles about -47, -326, -686
# and -1.45e6 rad/s). Both continuous: converted by ZOH at the trial's dt.
model:
  plant:
    num: [0.0274]                                      # K
    den: [8.87810e-12, 1.29136096e-05, 7.647908e-04, 0.0]   # J L, J R + b L, b R + K^2, 0
  controller:
    num: [0.1, 5.0]
    den: [0.001, 1.0]
perturb:
  plant.num.0: {relative: 0.2}   # torque constant K: ±20 %
  plant.den.1: {relative: 0.2}   # J R + b L (inertia term): ±20 %
samples: 200
seed: 2026
dt: 0.001
# The defaults of pd_type and model_free are tuned for the project's slider (H = 1 +
# 0.0128 s cancels its loop's lag; model_free's step 2e4 is for ‖P‖ ≈ 1/207.8 m/A): on
# this motor both diverge on the nominal model. Retuned here: pd_type without the
# derivative, two samples of lead and a 50 Hz Q-filter; model_free's step 1/‖P‖∞² with
# ‖P‖∞ = 0.2 rad/V (its bound is 2/‖P‖²). The model-based laws keep their defaults.
settings:
  pd_type: {kd_s: 0.0, lead_samples: 2, q_cutoff_hz: 50.0}
  model_free: {step_size: 25.0}
