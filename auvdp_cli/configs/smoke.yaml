# A short run of the paper scenario's three controllers, for CI.
name: smoke
duration: 3.0
dt: 0.1
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]
auxiliary: {kp: 10.0, kd: 10.0}
limits: {u_max: 500.0, du_max: 100.0}
controllers:
  - kind: pd
  - kind: nmpc
  - kind: inmpc
