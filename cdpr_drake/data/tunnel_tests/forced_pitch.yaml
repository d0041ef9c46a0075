# Forced pitch oscillation of the paper's rig at 30 m/s: alpha = 0 +- 2 deg at k = 0.05
# (f = 2 k V / (2 pi c) = 4.775 Hz with c = 0.1 m), the stiffness criterion (paper_section6),
# the balance with ideal and with realistic sensors, and the wind-off tare.
name: forced_pitch
scenario: paper_section6
# The tension distribution and the reference at the balance's 500 Hz: at 100 Hz their hold
# lags the 4.8 Hz motion and the body's pitch amplitude and phase miss the command by 2-4 %.
overrides: ["wind.airspeed=30.0", "tension.period=0.002", "reference_period=0.002"]
motion: !ForcedOscillation
  axis: pitch
  mean_deg: 0.0
  amplitude: 2.0
  frequency_hz: 4.7746482927568605    # k = omega c / (2 V) = 0.05
  cycles: 6
  ramp_cycles: 2
  lead_in: 0.5
moment_reference_point: [-0.025, 0.0, 0.0]   # the centre of gravity C, body [m]
reduction:
  discard_cycles: 1
tare: {}
sensor_sets: [ideal, realistic]
estimators: [desired, fk, fk_accelerometer]
