# Model mismatch: the plant's coefficients 20% above the model.
# The plant's hydrodynamic coefficients 20% above the controllers' model: inertia (with
# added mass), linear and quadratic damping. Longer, since the PD law is slow to settle.
name: mismatch
duration: 120.0
dt: 0.1
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]
auxiliary: {kp: 10.0, kd: 10.0}
limits: {u_max: 500.0, du_max: 100.0}
plant:
  mismatch: {M: 1.2, linear_damping: 1.2, quadratic_damping: 1.2}
controllers:
  - kind: pd
  - kind: nmpc
  - kind: inmpc
