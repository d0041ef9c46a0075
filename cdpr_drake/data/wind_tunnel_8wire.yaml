# The 6-DOF, 8-wire wind-tunnel suspension of Liu, Qiu and Duan (2011):
# Table 1 (geometry, mm) and Section 6 (wire, drives, aircraft model).
name: wind_tunnel_8wire
description: >-
  Liu, Qiu & Duan (2011), 1/18 wooden aircraft model on 8 wires, Table 1 and Section 6.
length_unit: mm          # every length below (pulley, attachment, com, position, winch_radius)
gravity: [0, 0, -9.81]    # m/s^2 always (length_unit does not apply to gravity)
body:
  mass: 1.0703363914373087   # kg, weight 10.5 N / 9.81 m/s^2
  com: [-25, 0, 0]       # C in the body frame
  inertia:               # kg m^2, the paper's I_o, body frame, about O' (the paper's Eq. 10 reference point)
    - [1.0726e-2, 0, -1.8748e-9]
    - [0, 2.8409e-2, 1.578e-4]
    - [-1.8748e-9, 1.578e-4, 3.8985e-2]
  inertia_about: origin
home:
  position: [0, 0, 420]
  rpy: [0, 0, 0]
wire_defaults:
  ea: 94247.0            # N, E = 120 GPa, d = 1 mm
  t_min: 10.0            # N
  t_max: 1200.0          # N
  damping: 0.0           # N s/m
drive_defaults:
  motor_inertia: 7.52e-4   # kg m^2, the paper's equivalent inertia on the motor shaft
  winch_inertia: 0.0
  motor_viscosity: 1.88e-4 # N m s, equivalent viscosity on the motor shaft
  winch_viscosity: 0.0
  winch_radius: 40         # mm
  reducer_ratio: 4.0
  torque_min: -15.8        # N m
  torque_max: 15.8
wires:
  - {name: w1, pulley: [0, 0, 0], attachment: [-438, 0, 0]}
  - {name: w2, pulley: [0, 0, 0], attachment: [275, 0, 0]}
  - {name: w3, pulley: [0, -605, 420], attachment: [-438, 0, 0]}
  - {name: w4, pulley: [0, -605, 420], attachment: [275, 0, 0]}
  - {name: w5, pulley: [0, 0, 840], attachment: [0, -255, 0]}
  - {name: w6, pulley: [0, 0, 840], attachment: [0, 255, 0]}
  - {name: w7, pulley: [0, 605, 420], attachment: [-438, 0, 0]}
  - {name: w8, pulley: [0, 605, 420], attachment: [275, 0, 0]}
