# BlueROV2 Heavy, parameter set A (the project's default vehicle).
# Source: M. von Benzon, F. F. Sorensen, E. Uth, J. Jouffroy, J. Liniger,
# S. Pedersen, "An Open-Source Benchmark Simulator: Control of a BlueROV2
# Underwater Robot", J. Mar. Sci. Eng. 10(12):1898, 2022, Table A1 (heavy).
# Thruster limits: Blue Robotics T200 data sheet at 16 V.
# Convention: Fossen, NED world, FRD body, origin CO; magnitudes positive.
name: bluerov2_heavy
citation: "von Benzon et al., J. Mar. Sci. Eng. 10(12):1898, 2022, Table A1 (heavy)"
mass: 13.5                 # kg
gravity: 9.82              # m/s^2
rho: 1000.0                # kg/m^3
volume: 0.0134             # m^3, displaced volume; B = rho*g*volume = 131.6 N
r_g: [0.0, 0.0, 0.0]       # m, centre of gravity in body FRD
r_b: [0.0, 0.0, -0.01]     # m, centre of buoyancy (1 cm above CG)
inertia: [0.26, 0.23, 0.37]          # kg m^2, Ix Iy Iz about CO (products zero)
added_mass: [6.36, 7.12, 18.68, 0.189, 0.135, 0.222]   # X_udot Y_vdot Z_wdot K_pdot M_qdot N_rdot
linear_damping: [13.7, 0.0, 33.0, 0.0, 0.8, 0.0]       # X_u Y_v Z_w K_p M_q N_r
quadratic_damping: [141.0, 217.0, 190.0, 1.19, 0.47, 1.5]  # X_u|u| ... N_r|r|
thrusters:
  max_forward: 50.0        # N, one T200 at 16 V
  max_reverse: 40.0        # N
  # "vectored + vertical" heavy layout, body FRD, positions in m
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
