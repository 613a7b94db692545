# The current scenario with the offset-free options on.
# 50 N in surge and sway, inertial frame, with the PID-type auxiliary law (integral term
# with anti-windup) for pd, and an estimate of the constant force fed to the prediction
# model and h(x) for the NMPCs. Compare with configs/current.yaml, the same sea without them.
name: offset-free
duration: 200.0
dt: 0.1
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]
auxiliary: {kp: 10.0, kd: 10.0, ki: 0.5, integral_limit: 100.0}
limits: {u_max: 500.0, du_max: 100.0}
disturbance:
  frame: inertial
  constant: [50.0, 50.0, 0.0]      # N, N, N m
controllers:
  - kind: pd
  - kind: nmpc
    disturbance_estimate: {gain: 0.2}
  - kind: inmpc
    disturbance_estimate: {gain: 0.2}
