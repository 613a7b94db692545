# Thruster faults: one stuck at zero, another at half capacity.
# Thruster 2 fails (stuck at zero) 5 s into the manoeuvre; thruster 4 at half capacity
# from 20 s. The controllers do not know: they still allocate over four thrusters.
name: fault
duration: 80.0
dt: 0.1
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]
auxiliary: {kp: 10.0, kd: 10.0}
limits: {u_max: 500.0, du_max: 100.0}
faults:
  - {thruster: 2, start: 5.0, capacity: 0.0}
  - {thruster: 4, start: 20.0, capacity: 0.5}
controllers:
  - kind: pd
  - kind: nmpc
  - kind: inmpc
