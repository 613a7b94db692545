# The paper scenario under a constant 50 N ocean current.
# The current pushes in surge and sway (inertial frame) on the three controllers. How far
# from the target do they hold?
name: current
duration: 80.0
dt: 0.1
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]
auxiliary: {kp: 10.0, kd: 10.0}
limits: {u_max: 500.0, du_max: 100.0}
disturbance:
  frame: inertial
  constant: [50.0, 50.0, 0.0]      # N, N, N m
controllers:
  - kind: pd
  - kind: nmpc
  - kind: inmpc
