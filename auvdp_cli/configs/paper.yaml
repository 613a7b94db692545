# Section V of the paper: the Falcon AUV under three controllers.
# Shen & Shi, "NMPC Design for AUV Dynamic Positioning Control with Incremental Input
# Constraints": from x(0) to the origin by the PD law (5), the NMPC (4) and the NMPC (19).
name: paper
duration: 60.0            # s
dt: 0.1                   # sampling period delta, s
x0: [-5.0, 5.0, -1.5707963267948966, 0.0, 0.0, 0.0]   # [x, y, psi, u, v, r]; psi = -pi/2
target: [0.0, 0.0, 0.0]   # DP target pose [x, y, psi]
auxiliary:                # the PD law (5), also h(x) of both NMPCs
  kp: 10.0                # K_p = 10 I
  kd: 10.0                # K_d = 10 I
limits:
  u_max: 500.0            # N, per thruster
  du_max: 100.0           # N per sample
controllers:
  - kind: pd
  - kind: nmpc
    horizon: 5
    Q: &Q [1.0e4, 1.0e4, 1.0e2, 1.0e1, 1.0e1, 1.0e1]   # the paper prints five entries; see docs/theory.md
    R: &R [5.0e-3, 5.0e-3, 5.0e-2]                     # 5 diag(1e-3, 1e-3, 1e-2), weights tau
    P: &P [1.0e3, 1.0e3, 1.0e1, 1.0, 1.0, 1.0]         # Q_f of Section V
  - kind: inmpc
    horizon: 5
    Q: *Q
    R: *R
    P: *P
    H: 200.0
    # tau_max and dtau_max are left to follow the limits: u_max / ||B+||_inf = 318.1 of
    # (11) and du_max / (2 ||B+||_inf) = 31.8, the first term of (21) (the paper prints them
    # rounded: 318 and 31.8). Pinning them here would stop a sweep over u_max or du_max
    # from moving them (auvdp sweep then refuses such an axis).
