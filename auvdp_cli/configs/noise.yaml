# Measurement noise on the state the controllers see.
# The log keeps the true state as x and the measured one as x_meas: 2 cm, 0.3 deg, and
# small velocity noise.
name: noise
duration: 60.0
dt: 0.1
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]
auxiliary: {kp: 10.0, kd: 10.0}
limits: {u_max: 500.0, du_max: 100.0}
measurement:
  noise_std: [0.02, 0.02, 0.005, 0.005, 0.005, 0.002]
  seed: 3
controllers:
  - kind: pd
  - kind: nmpc
  - kind: inmpc
