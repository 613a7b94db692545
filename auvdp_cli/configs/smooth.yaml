# The paper scenario with a rate weight against chattering.
# configs/paper.yaml with a remedy for the chattering of both NMPCs:
# a rate weight R_delta on the force increments Delta tau_k = tau_k - tau_k-1 over the
# horizon, Delta tau_0 from the force applied at the previous sample. It changes the cost
# only: every constraint of (4) and (19), and with them Theorems 1-4, stay as they are.
# Why the NMPCs chatter, and what this costs in settling time: docs/smoothness.md.
#   auvdp run configs/smooth.yaml             # -> results/smooth/
name: smooth
duration: 60.0
dt: 0.1
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]
target: [0.0, 0.0, 0.0]
auxiliary: {kp: 10.0, kd: 10.0}
limits: {u_max: 500.0, du_max: 100.0}
controllers:
  - kind: pd
  - kind: nmpc
    horizon: 5
    Q: &Q [1.0e4, 1.0e4, 1.0e2, 1.0e1, 1.0e1, 1.0e1]
    R: &R [5.0e-3, 5.0e-3, 5.0e-2]
    P: &P [1.0e3, 1.0e3, 1.0e1, 1.0, 1.0, 1.0]
    R_delta: &Rd [5.0e-3, 5.0e-3, 0.3]   # X and Y as R; the yaw moment, where it chatters, 6x R
  - kind: inmpc
    horizon: 5
    Q: *Q
    R: *R
    P: *P
    H: 200.0
    R_delta: *Rd
