# A wave-like force (two sinusoids) with a little seeded noise.
name: waves
duration: 80.0
dt: 0.1
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]
auxiliary: {kp: 10.0, kd: 10.0}
limits: {u_max: 500.0, du_max: 100.0}
disturbance:
  frame: inertial
  waves:
    - {amplitude: [30.0, 20.0, 2.0], period: 8.0}
    - {amplitude: [10.0, 15.0, 1.0], period: 3.1, phase: 1.0}
  noise_std: [5.0, 5.0, 0.5]
  seed: 7
controllers:
  - kind: pd
  - kind: nmpc
  - kind: inmpc
