# The three controllers of the paper on a BlueROV2 Heavy.
# Its model: von Benzon et al. 2022, Table A1 (see docs/vehicles/bluerov2-heavy.md).
# A 2.5 m offset with a 0.8 rad heading error, the T200 thrusters at 16 V (51.5 N forward,
# 39.9 N reverse: asymmetric), and gains sized so that `auvdp check configs/bluerov2.yaml`
# shows (11), (12), (17) and (31) holding for this start.
name: bluerov2
duration: 60.0            # s
dt: 0.1                   # sampling period delta, s
x0: [-2.0, 1.5, 0.8, 0.0, 0.0, 0.0]   # [x, y, psi, u, v, r]
target: [0.0, 0.0, 0.0]
vehicle:
  preset: bluerov2-heavy
auxiliary:                # the PD law (5), also h(x) of both NMPCs
  kp: 2.0
  kd: 2.0
limits:
  u_max: 51.5             # N, T200 forward thrust at 16 V
  u_min: [-39.9, -39.9, -39.9, -39.9]   # N, T200 reverse thrust at 16 V
  du_max: 10.0            # N per sample
controllers:
  - kind: pd
  - kind: nmpc
    horizon: 5
  - kind: inmpc
    horizon: 5
    # tau_max, dtau_max follow the limits: u_bar / ||B+||_inf and du_max / (2 ||B+||_inf),
    # with u_bar = 39.9 N the inner symmetric bound of the asymmetric box
