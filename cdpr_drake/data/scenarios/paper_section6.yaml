# The paper's Section 6 experiment (Liu, Qiu & Duan 2011): home position, pitch ramp
# beta_d = pi/30 - (pi/45) t for 4 s, 30 m/s wind, the paper's gains and weights.
# Tags (!Name) choose the block for each Union field; see cdpr_drake/scenario/scenario.py.
name: paper_section6_stiffness
rig: ""                       # "" = the seed rig shipped with the package
duration: 4.0
random_seed: 0
log_period: 0.002
log_mode: dense                # samples on the 2-ms grid that do not end integrator steps
reference_period: 0.01         # IK sampled at 100 Hz, Taylor-held in between (0 = every stage)
simulator_config:              # explicit and error-controlled: keeps the wire mode (README)
  integration_scheme: runge_kutta3
  accuracy: 2.0e-4             # pitch error within 2 % pointwise of a tight RK5 run
  max_step_size: 0.00125       # near RK3's stability limit for the ~1350 rad/s wire mode
  use_error_control: true
trajectory: !PitchRampTrajectory
  beta_start: 0.10471975511965977    # pi/30 rad
  beta_rate: -0.06981317007977318    # -pi/45 rad/s
wind: !QuasiSteadyWind
  airspeed: 30.0
tension:
  period: 0.01
  criterion: !StiffnessCriterion
    weights: [0.3, 0.3, 0.4]
    normalization: elastic
  infeasible_policy: keep_nearest
  bound_margin: 15.0           # N inside [t_min, t_max]: the wind (not in the feed-forward)
                               # then keeps the actual tensions inside the limits
  include_wind_estimate: false
controller: !PdFeedforwardConfig
  kp: [10, 10, 5.5, 5.5, 5.5, 5.5, 5.5, 5.5]
  kd: [0.25, 0.25, 0.15, 0.15, 0.15, 0.15, 0.15, 0.15]
  servo_period: 0.0            # continuous; a sampled servo needs <= 1 ms (docs/model.md §9.4)
