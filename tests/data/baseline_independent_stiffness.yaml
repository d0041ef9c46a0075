name: paper_section6_stiffness
rig: ''
duration: 4.0
random_seed: 0
log_period: 0.002
reference_period: 0.01
simulator_config:
  integration_scheme: runge_kutta3
  max_step_size: 0.002
  accuracy: 0.001
  use_error_control: true
  start_time: 0.0
  target_realtime_rate: 0.0
  publish_every_time_step: false
trajectory:
  beta_start: 0.10471975511965977
  beta_rate: -0.06981317007977318
wind:
  airspeed: 30.0
  flow_direction: [-1.0, 0.0, 0.0]
  air_density: 1.225
  area: 0.051
  chord: 0.1
  span: 0.51
  reference_point: [-0.035, 0.0, 0.0]
  zero_lift_alpha: -0.03490658503988659
  stall_alpha: 0.30543261909900765
  stall_sharpness: 50.0
  cd0: 0.025
  oswald_efficiency: 0.8
  cd90: 1.2
  cm0: 0.02
  stall_cp_offset: 0.25
  alpha_table: []
  cl_table: []
  cd_table: []
  cm_table: []
  cy_beta: -0.564
  cl_beta: -0.074
  cn_beta: 0.071
  cm_q: -9.96
  cl_p: -0.41
  cn_r: -0.125
  turbulence:
    std: [0.0, 0.0, 0.0]
    length_scale: 0.2
    sample_period: 0.001
tension:
  period: 0.01
  criterion:
    weights: [0.3, 0.3, 0.4]
    normalization: elastic
  infeasible_policy: keep_nearest
  include_wind_estimate: false
  bound_margin: 15.0
controller:
  kp: [10.0, 10.0, 5.5, 5.5, 5.5, 5.5, 5.5, 5.5]
  kd: [0.25, 0.25, 0.15, 0.15, 0.15, 0.15, 0.15, 0.15]
  servo_period: 0.0
