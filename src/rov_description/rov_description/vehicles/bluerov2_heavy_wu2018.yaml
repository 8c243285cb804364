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
  max_forward: 50.0
  max_reverse: 40.0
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
