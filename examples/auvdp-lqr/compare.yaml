# The paper scenario (configs/paper.yaml, Section V) with the example plug-in beside the
# three built-in kinds:  auvdp run examples/auvdp-lqr/compare.yaml
# (`make install` installs the plug-in; `kind: auvdp_lqr:LQR` names it without the entry point.)
name: compare-lqr
duration: 60.0
dt: 0.1
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]
target: [0.0, 0.0, 0.0]
auxiliary: {kp: 10.0, kd: 10.0}
limits: {u_max: 500.0, du_max: 100.0}
controllers:
  - kind: pd
  - kind: nmpc
    Q: &Q [1.0e4, 1.0e4, 1.0e2, 1.0e1, 1.0e1, 1.0e1]
    R: &R [5.0e-3, 5.0e-3, 5.0e-2]
    P: [1.0e3, 1.0e3, 1.0e1, 1.0, 1.0, 1.0]
  - kind: inmpc
    Q: *Q
    R: *R
    P: [1.0e3, 1.0e3, 1.0e1, 1.0, 1.0, 1.0]
    H: 200.0
  - kind: lqr         # the plug-in: the LQR of the same weights on the linearized model
    Q: *Q
    R: *R
