"""Every tolerance the tests use, in one place, each with its unit and reason."""

#: CasADi vs Pinocchio tool position [mm]: both are double-precision products of the same
#: transforms; 2 m lever arms give ~1e-12 mm round-off, so 1e-9 mm leaves a wide margin.
FK_POSITION_MM = 1e-9
#: CasADi vs Pinocchio tool orientation [rad]: angle of R_a^T R_b.
FK_ROTATION_RAD = 1e-12
#: Finite-difference step for Jacobians [rad].
FD_STEP_RAD = 1e-6
#: Central differences with h = 1e-6 rad: truncation ~ h^2 * 2e3 mm, round-off ~ 2e3 * 1e-16 / h.
JACOBIAN_FD_MM_PER_RAD = 1e-5
#: CasADi vs Pinocchio Jacobians [mm/rad] and [rad/rad]: analytic on both sides.
JACOBIAN_PIN = 1e-8
#: URDF stores lengths in metres with 9 significant digits: 1e-6 mm.
URDF_POSITION_MM = 1e-6
#: Whole-path NLP: TCP residual at every waypoint [mm] (issue target: below 1e-6 mm).
PATH_POSITION_MM = 1e-6
#: Drill-axis error beyond the allowed cone [rad]: acos near 1 resolves only ~1.5e-8 rad.
PATH_AXIS_RAD = 1e-7
#: Slack on eta and the joint limits [rad]: IPOPT meets bounds to its constraint tolerance.
PATH_BOUND_RAD = 1e-8
#: Fixture geometry: support distances and reach compare floats built from mm values [mm].
FIXTURE_MM = 1e-6
#: SaD step geometry: rotated pins land on lattice pins [mm].
LATTICE_MM = 1e-6
#: Lowest point of a capsule by the CasADi chain vs coal's distance [mm]: both double precision.
CLEARANCE_MM = 1e-6
#: A cylinder's rim in the NLP is smoothed: sqrt(ux^2 + uy^2 + 1e-6) lowers it by at most
#: r * 1e-3 (0.04 mm for the 40 mm spindle) [mm].
CYLINDER_RIM_MM = 0.05
#: The validator's lower bounds against coal's exact distance [mm] (GJK's tolerance).
CLEARANCE_BOUND_MM = 1e-4
#: The clearance row's gradient vs central differences (h = 1e-6 rad on ~2 m levers) [mm/rad].
CLEARANCE_FD_MM_PER_RAD = 1e-4
#: The global fixture model's times are whole milliseconds rounded down (schedule/joint.py), so
#: it may lie below the LP's makespan for the same goals; it never lies above it [s].
SCHEDULE_MODEL_S = 1e-9
#: hess_lag against central differences of the Lagrangian's gradient (h = 1e-6 rad): truncation
#: ~ h^2 * third derivatives, round-off ~ 1e-16 * |grad| / h, relative to the largest entry [-].
HESSIAN_FD = 1e-6
#: The time plan's LP against a hand computation: HiGHS's feasibility tolerance (1e-7) on times of
#: ~30 s, and the plan's rounding to 1e-9 s [s].
SCHEDULE_LP_S = 1e-6
#: The placement MILP's objective against brute force: HiGHS's MIP gap on an objective of ~12 [-].
PLACEMENT_OBJECTIVE = 1e-6
#: The assignment MILP's makespan against brute force [-, relative]: HiGHS's default MIP gap (1e-4).
ASSIGNMENT_MILP_REL = 1e-4
#: The 3D view's numpy FK (coordplan.view.kinematics) against the plan's holes [mm]: the planner
#: puts the TCP on each hole's axis within ~1e-6 mm at every stroke sample (measured on mrroc_m3:
#: at most 1.1e-6 mm), so 1e-4 mm would catch a wrong DH row, base or tool by far.
VIEW_FK_MM = 1e-4
#: The page's FK (viewer.js, from float32 joint angles) against numpy's from the float64 samples
#: [mm]: float32 rounds an angle by <= 2.4e-7 rad (|q| < 4 rad); six joints on levers <= 2 m give
#: <= 3e-3 mm.
VIEW_PAGE_FK_MM = 1e-2
#: The page's agent poses against the plan's supports [mm]: the scene's keys are rounded to 1e-3 mm
#: (bases) and 1e-4 mm (heads).
VIEW_KEY_MM = 1e-3
#: Plate model (Morley, 10 mm mesh on a 600 x 400 mm plate) vs Navier's series, simply supported
#: plate under a central point load [-] (the issue's 1 %; measured 0.6 %).
PLATE_NAVIER_REL = 0.01
#: Clamped circular plate (R = 200 mm, 8 mm mesh, 128-gon) vs P a^2 / (16 pi D) [-] (the issue's
#: 2 %; measured 1.1 %).
PLATE_CLAMPED_CIRCLE_REL = 0.02
#: Gravity sag of a simply supported strip (200 x 1000 mm, 10 mm mesh) vs 5 q L^4 / (384 D) [-]
#: (measured 0.2 %; the 1000 mm length leaves 0.4 % of end effect at the middle, Navier).
PLATE_STRIP_REL = 0.01
#: Equilibrium: the heads' and the edge's reactions against the load [-] (round-off).
PLATE_EQUILIBRIUM_REL = 1e-9
#: The set's factorisation (QDLDL's LDL^T) vs scipy's spsolve of the same system [-] (round-off
#: of two factorisations).
PLATE_SCHUR_REL = 1e-8
#: Arm compliance vs finite differences of the same chain's equilibrium under springs [-]: the
#: linear model against the exact small-load answer (second order in the load: 1e-4 relative at
#: 1 N on ~1e-3 mm).
COMPLIANCE_FD_REL = 1e-3
#: What one stroke timed again with ramps (timing/retime.py: a joint that would reverse
#: instantly at the stroke's bottom, beyond its acceleration limit) may add over the paper's
#: instant reversal [s] (measured: mrroc_50x100's H37, 3.000 -> 3.006 s).
RAMPED_STROKE_EXTRA_S = 0.01

#: A home move taken as the straight joint line against the home-move NLP solved from its default
#: start, where no row binds: the line is the objective's exact minimiser, IPOPT stops within its
#: tolerance of it (measured 2.2e-5 rad on paper_close_even; 1e-4 rad moves the TCP < 0.2 mm) [rad].
HOME_LINE_RAD = 1e-4

#: The validator's two kinematics (numpy DH frames, Pinocchio) on the same tool frame [mm] and [rad]
#: (double-precision round-off over 2 m levers is ~1e-12 mm; the validator's own rule allows 1e-6 mm).
VALIDATOR_KINEMATICS_MM = 1e-8
VALIDATOR_KINEMATICS_RAD = 1e-11
