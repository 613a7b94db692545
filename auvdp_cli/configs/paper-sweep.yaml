# The paper scenario swept over kp = kd and du_max, for both NMPCs.
# How do the gains of the auxiliary law and the increment limit trade settling time
# against actuation?
#   auvdp sweep configs/paper-sweep.yaml              # -> results/paper-sweep/
# tau_max and dtau_max are left out, so they follow u_max and du_max: (11) and (21).
name: paper
duration: 60.0
dt: 0.1
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]
auxiliary: {kp: 10.0, kd: 10.0}
limits: {u_max: 500.0, du_max: 100.0}
controllers:
  - kind: nmpc
  - kind: inmpc
sweep:
  zip:                       # one axis: kp = kd as in the paper
    auxiliary.kp: [5, 10, 20]
    auxiliary.kd: [5, 10, 20]
  grid:
    limits.du_max: [50, 100, 200]
