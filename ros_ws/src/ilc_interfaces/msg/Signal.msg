# One named signal of a trial, sampled at TrialData.dt_s from t = 0.
# Sign convention of the tracking error: e = r - y (reference minus measured).

string name      # signal name, e.g. "r", "y", "e", "u_fb", "u_ff", "u"
string joint     # joint the signal belongs to; '' = trial-wide (e.g. time)
string unit      # SI unit of values, e.g. "m", "m/s", "A", "s"
float64[] values # one value per sample, in unit
