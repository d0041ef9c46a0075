# Pitch-pause polar of the paper's rig at 30 m/s, alpha = -6 .. +10 deg (the paper's sweep),
# the stiffness criterion, ideal and realistic sensors, the wind-off tare.
name: pitch_polar
scenario: paper_section6
motion: !PitchPause
  alphas_deg: [-6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0, 8.0, 10.0]
  dwell: 0.8
  transition: 0.4
moment_reference_point: [-0.025, 0.0, 0.0]   # the centre of gravity C, body [m]
reduction:
  averaging_window: 0.4
tare: {}
sensor_sets: [ideal, realistic]
estimators: [desired, fk, fk_accelerometer]
