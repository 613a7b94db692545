# Settling time against smoothness over the rate weight R_delta.
# The trade-off of docs/smoothness.md: the paper scenario, the paper's Q, with R_delta =
# s [0.005, 0.005, 0.3] for s = 0, 0.25, 0.5, 1, 2, 4, 8 (s = 1: the first rate weight tried;
# configs/smooth.yaml has another, and a heading weight), for both NMPCs: settling time
# against the total variation of the thrusts.
#   auvdp sweep configs/smooth-sweep.yaml     # -> results/smooth-sweep/
# R_delta is a parameter of the compiled code: the whole sweep compiles one solver a kind.
name: smooth
duration: 60.0
dt: 0.1
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]
auxiliary: {kp: 10.0, kd: 10.0}
limits: {u_max: 500.0, du_max: 100.0}
controllers:
  - kind: nmpc
    R_delta: [0.005, 0.005, 0.3]
  - kind: inmpc
    R_delta: [0.005, 0.005, 0.3]
sweep:
  zip:                       # one axis: the scale s of both NMPCs' R_delta
    controllers.nmpc.R_delta.0: [0, 0.00125, 0.0025, 0.005, 0.01, 0.02, 0.04]
    controllers.nmpc.R_delta.1: [0, 0.00125, 0.0025, 0.005, 0.01, 0.02, 0.04]
    controllers.nmpc.R_delta.2: [0, 0.075, 0.15, 0.3, 0.6, 1.2, 2.4]
    controllers.inmpc.R_delta.0: [0, 0.00125, 0.0025, 0.005, 0.01, 0.02, 0.04]
    controllers.inmpc.R_delta.1: [0, 0.00125, 0.0025, 0.005, 0.01, 0.02, 0.04]
    controllers.inmpc.R_delta.2: [0, 0.075, 0.15, 0.3, 0.6, 1.2, 2.4]
