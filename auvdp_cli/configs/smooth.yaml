# The paper scenario with a cost retuned against chattering.
# configs/paper.yaml with two changes to the cost of both NMPCs, none to their constraints:
# - a rate weight R_delta on the force increments Delta tau_k = tau_k - tau_k-1 over the
#   horizon, Delta tau_0 from the force applied at the previous sample: surge heaviest (it
#   flattens the start pulse of nmpc), sway lighter (its braking near the target stays
#   quick), yaw, where the chattering is, 3;
# - the heading weight of Q, 1e2 -> 1.5e3: with the rate weight the heading settles last.
# Every constraint of (4) and (19), and with them Theorems 1-4, stay as they are.
# Why the NMPCs chatter, what this costs, and what else was tried: docs/smoothness.md.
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
    Q: &Q [1.0e4, 1.0e4, 1.5e3, 1.0e1, 1.0e1, 1.0e1]   # the paper's, but heading 1.5e3 (1e2)
    R: &R [5.0e-3, 5.0e-3, 5.0e-2]                     # the paper's
    P: &P [1.0e3, 1.0e3, 1.0e1, 1.0, 1.0, 1.0]         # the paper's
    R_delta: &Rd [0.75, 0.15, 3.0]
  - kind: inmpc
    horizon: 5
    Q: *Q
    R: *R
    P: *P
    H: 200.0
    R_delta: *Rd
