# BlueROV2 Heavy, parameter set B (alternative).
# Source: C.-J. Wu, "6-DoF Modelling and Control of a Remotely Operated
# Vehicle", Master's thesis, Flinders University, 2018.
# The thesis gives W = 112.8 N and B = 114.8 N (2 N buoyant); B is given
# directly here instead of a displaced volume.
# Thrusters: same hardware as set A (8 x T200 at 16 V).
name: bluerov2_heavy_wu2018
citation: "C.-J. Wu, 6-DoF Modelling and Control of a ROV, MSc thesis, Flinders University, 2018"
mass: 11.5
gravity: 9.81
rho: 1000.0
buoyancy: 114.8            # N
r_g: [0.0, 0.0, 0.02]
r_b: [0.0, 0.0, 0.0]
inertia: [0.16, 0.16, 0.16]
added_mass: [5.5, 12.7, 14.57, 0.12, 0.12, 0.12]
linear_damping: [4.03, 6.22, 5.18, 0.07, 0.07, 0.07]
quadratic_damping: [18.18, 21.66, 36.99, 1.55, 1.55, 1.55]
thrusters:
  # Limits of one T200 at the supply voltage below (Blue Robotics, "T200
  # Public Performance Data": about 50 N forward / 40 N reverse at 16 V).
  max_forward: 50.0        # N, one T200 at 16 V (cited)
  max_reverse: 40.0        # N, at 16 V (cited)
  voltage: 16.0            # V, the supply voltage of max_forward/max_reverse
  names: [t1, t2, t3, t4, t5, t6, t7, t8]
  # Thrust vs servo pulse and supply voltage (rov_description/thrusters.py).
  # CITED (Blue Robotics, "T200 Public Performance Data", thrust/current/power
  # vs PWM pulse at 10-20 V; figures as given in the project's reference notes,
  # not read from the table itself): full-command thrust 35 N forward / 29 N
  # reverse at 12 V, 50 / 40 N at 16 V; pulse 1100-1900 us, 1500 us stop,
  # dead band about +-25 us; thrust roughly quadratic in the pulse offset.
  # MODEL (this project's interpolation, not data):
  #  - thrust = F_fwd(V) ((pwm - 1500) / 400)^exponent above 1525 us,
  #    -F_rev(V) ((1500 - pwm) / 400)^exponent below 1475 us, 0 in between;
  #  - F_fwd(V), F_rev(V): through the cited points, linear in log V - log F
  #    between them and along the end segment outside (a power law
  #    F ~ V^a, a = 1.24 forward and 1.12 reverse from the 12 and 16 V points);
  #  - electrical power P = power_coefficient |thrust|^power_exponent, the
  #    same at every voltage: the exponent 1.5 is ideal momentum theory
  #    (P = T^1.5 / sqrt(2 rho A)); the coefficient 1.1 W/N^1.5 is an
  #    ASSUMPTION (an overall efficiency of ~30 % for a 76 mm propeller disc),
  #    about 390 W at 50 N; it is not fitted to the T200 table.
  curve:
    source: "Blue Robotics, T200 Public Performance Data (thrust, current, power vs PWM at 10-20 V)"
    cited:
      voltage: [12.0, 16.0]          # V
      max_forward: [35.0, 50.0]      # N at 1900 us
      max_reverse: [29.0, 40.0]      # N at 1100 us
    pwm_min: 1100.0          # us (cited)
    pwm_max: 1900.0          # us (cited)
    pwm_stop: 1500.0         # us (cited)
    dead_band: 25.0          # us either side of pwm_stop (cited, "about")
    exponent: 2.0            # model: "roughly quadratic"
    voltage_range: [10.0, 20.0]      # V, the range of the published tables
    power_coefficient: 1.1   # W / N^1.5, model (assumption, see above)
    power_exponent: 1.5      # model (momentum theory)
  positions:
    - [0.156, 0.111, 0.085]
    - [0.156, -0.111, 0.085]
    - [-0.156, 0.111, 0.085]
    - [-0.156, -0.111, 0.085]
    - [0.120, 0.218, 0.0]
    - [0.120, -0.218, 0.0]
    - [-0.120, 0.218, 0.0]
    - [-0.120, -0.218, 0.0]
  directions:
    - [0.707, -0.707, 0.0]
    - [0.707, 0.707, 0.0]
    - [-0.707, -0.707, 0.0]
    - [-0.707, 0.707, 0.0]
    - [0.0, 0.0, -1.0]
    - [0.0, 0.0, 1.0]
    - [0.0, 0.0, 1.0]
    - [0.0, 0.0, -1.0]
