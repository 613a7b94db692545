# Monte Carlo: 20 random starts under waves and measurement noise.
# 20 random initial poses in the region of attraction (17) around the target, each with
# its own disturbance and noise seeds, under waves and measurement noise.
#   auvdp sweep configs/montecarlo.yaml
name: montecarlo
duration: 60.0
dt: 0.1
x0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]      # replaced by the Monte Carlo samples
auxiliary: {kp: 10.0, kd: 10.0}
limits: {u_max: 500.0, du_max: 100.0}
disturbance:
  waves: [{amplitude: [20.0, 20.0, 2.0], period: 8.0}]
  noise_std: [5.0, 5.0, 0.5]
measurement:
  noise_std: [0.02, 0.02, 0.005, 0.005, 0.005, 0.002]
controllers:
  - kind: nmpc
  - kind: inmpc
sweep:
  montecarlo: {samples: 20, seed: 1, state: pose}
