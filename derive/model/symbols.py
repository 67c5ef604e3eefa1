"""Every symbol of the model and the controllers, in one place (paper eq. (1) and Table I).

Conventions (stated once here and in the README):

* World frame N: X, Y horizontal, Z up (right-handed). The robot's position (x, y) is the point
  of the axle midpoint projected on the ground.
* Yaw theta: rotation about +Z, counter-clockwise seen from above; theta = 0 faces +X. The
  heading frame A has a_x forward, a_y to the robot's left (along the axle), a_z up.
* The right wheel is at -b a_y, the left wheel at +b a_y.
* Tilt alpha: rotation of the body about +a_y, so alpha > 0 tilts the body forward (its centre of
  mass ahead of the axle). The body's centre of mass sits at c_z along the body's own z axis.
* Wheel angles phi_r, phi_l: rotation of each wheel about +a_y measured in A (absolute spin), so
  rolling forward is phi_dot > 0 and the rolling constraint gives phi_dot = (v +- b omega) / R.
* Motor torques tau_r, tau_l act on each wheel about +a_y, with the reaction on the body, so
  positive torques drive the robot forward; u = [tau_r, tau_l] as in (2).
* State x = [x, y, theta, alpha, omega_alpha, v, omega] as in (1): omega_alpha = alpha_dot,
  v is the forward speed of the axle midpoint, omega = theta_dot.

Dimensions are carried as exponents of (mass, length, time) for the audit's dimension check.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

Dim = tuple[int, int, int]  # exponents of kg, m, s

DIMLESS: Dim = (0, 0, 0)


@dataclass(frozen=True)
class Param:
    """One physical parameter: its symbol, unit, Table I value and dimension."""

    name: str
    symbol: sp.Symbol
    unit: str
    value: float
    dim: Dim
    description: str

    source: str = "Table I"

    @property
    def positive(self) -> bool:
        """Must be > 0 (masses, lengths, inertias, g); c_z may take any sign, the rotor
        inertia may be 0 (``nonnegative``), the gear ratio any sign but 0 (``nonzero``)."""
        return self.name not in ("cz", "rotor_inertia", "gear_ratio")

    @property
    def nonzero(self) -> bool:
        """Must be != 0: the gear ratio (negative: the rotor turns against the wheel, issue #18
        item 10; derive.model.actuators' N_e)."""
        return self.name == "gear_ratio"

    @property
    def nonnegative(self) -> bool:
        """Must be >= 0 (the rotor inertia: 0 is the paper's model, no rotors)."""
        return self.name == "rotor_inertia"


def _p(name: str, latex: str, unit: str, value: float, dim: Dim, description: str,
       source: str = "Table I") -> Param:
    assumptions = ({"nonnegative": True} if name == "rotor_inertia" else
                   {"real": True, "nonzero": True} if name == "gear_ratio" else {"positive": True})
    return Param(name, sp.Symbol(latex, **assumptions), unit, value, dim, description, source)


# Order is the contract of every generated function's p argument (issue #2).
PARAMS: tuple[Param, ...] = (
    _p("Ixx", "I_xx", "kg m^2", 2.1073, (1, 2, 0), "body inertia about its x (forward) axis"),
    _p("Iyy", "I_yy", "kg m^2", 1.8229, (1, 2, 0), "body inertia about its y (axle) axis"),
    _p("Izz", "I_zz", "kg m^2", 0.649, (1, 2, 0), "body inertia about its z (up) axis"),
    _p("R", "R", "m", 0.21, (0, 1, 0), "wheel radius"),
    _p("cz", "c_z", "m", 0.21, (0, 1, 0), "height of the body's centre of mass above the axle"),
    _p("Iwa", "I_wa", "kg m^2", 0.1563, (1, 2, 0), "wheel inertia about its axle"),
    _p("Iwd", "I_wd", "kg m^2", 0.0781, (1, 2, 0), "wheel inertia about a diameter"),
    _p("Mb", "M_b", "kg", 70.0, (1, 0, 0), "mass of the pendulum body"),
    _p("Mw", "M_w", "kg", 4.0, (1, 0, 0), "mass of each wheel"),
    _p("b", "b", "m", 0.2, (0, 1, 0), "half the distance between the wheels"),
    _p("g", "g", "m/s^2", 9.81, (0, 1, -2), "gravitational acceleration",
       "standard gravity (not in Table I)"),
    # The motors' rotors as bodies of the model (issue #11, derive.actuators): the value is the
    # default, 0 = no rotors, the paper's model exactly (whatever the gear ratio).
    _p("rotor_inertia", "J_m", "kg m^2", 0.0, (1, 2, 0),
       "spin inertia of each motor's rotor, motor side (0: no rotors, the paper's model)",
       "ours: [motors] rotor_inertia; 0 = the paper"),
    _p("gear_ratio", "N", "1", 1.0, DIMLESS,
       "rotor turns per wheel turn relative to the body, negative if the rotor turns against "
       "the wheel (its sign matters only with a rotor inertia)",
       "ours: [motors] gear_ratio; 1 = direct drive"),
)

Ixx, Iyy, Izz, R, cz, Iwa, Iwd, Mb, Mw, b, g, J_m, N_g = (p.symbol for p in PARAMS)
#: The body's parameters of the paper (Table I and g): p without the rotor entries.
BODY_PARAMS: tuple[Param, ...] = PARAMS[:11]
PARAM_SYMBOLS: tuple[sp.Symbol, ...] = tuple(p.symbol for p in PARAMS)
TABLE_I: dict[sp.Symbol, float] = {p.symbol: p.value for p in PARAMS}

# State (1).
x, y, theta, alpha = sp.symbols("x y theta alpha", real=True)
omega_alpha, v, omega = sp.symbols("omega_alpha v omega", real=True)
STATE: tuple[sp.Symbol, ...] = (x, y, theta, alpha, omega_alpha, v, omega)
STATE_NAMES: tuple[str, ...] = ("x", "y", "theta", "alpha", "omega_alpha", "v", "omega")
STATE_UNITS: tuple[str, ...] = ("m", "m", "rad", "rad", "rad/s", "m/s", "rad/s")

# Wheel angles (the mechanics' coordinates q[4], q[5]; not in the state) and the rates of the
# speeds nu = [omega_alpha, v, omega] (the last three entries of x_dot).
phi_r, phi_l = sp.symbols("phi_r phi_l", real=True)
omega_alpha_dot, v_dot, omega_dot = sp.symbols("omegadot_alpha vdot omegadot", real=True)

# Inputs of (2) and the decoupled torques of (3)-(6).
tau_r, tau_l = sp.symbols("tau_r tau_l", real=True)
INPUT: tuple[sp.Symbol, ...] = (tau_r, tau_l)
C_theta, C_y = sp.symbols("C_theta C_y", real=True)

# Symbols the printed model uses for its own derivatives: theta_dot and alpha_dot are omega and
# omega_alpha of the state (the print mixes both spellings).
theta_dot, alpha_dot = omega, omega_alpha

# Groupings of the printed model, used as opaque symbols in transcriptions and repairs.
D_alpha, G_alpha, K_alpha, H_bar = sp.symbols("D_alpha G_alpha K_alpha Hbar", real=True)

DIMENSIONS: dict[sp.Symbol, Dim] = {p.symbol: p.dim for p in PARAMS}
DIMENSIONS.update(
    {
        x: (0, 1, 0),
        y: (0, 1, 0),
        theta: DIMLESS,
        alpha: DIMLESS,
        omega_alpha: (0, 0, -1),
        v: (0, 1, -1),
        omega: (0, 0, -1),
        phi_r: DIMLESS,
        phi_l: DIMLESS,
        omega_alpha_dot: (0, 0, -2),
        v_dot: (0, 1, -2),
        omega_dot: (0, 0, -2),
        tau_r: (1, 2, -2),
        tau_l: (1, 2, -2),
        C_theta: (1, 2, -2),
        C_y: (1, 2, -2),
        D_alpha: (2, 4, 0),
        G_alpha: (1, 4, 0),
        K_alpha: (0, 1, 0),
        H_bar: (2, 4, 0),
    }
)


# --- Controllers (Sections III-IV) -------------------------------------------------------------

# Reference (8): pose, speeds and their time derivatives. Layout of the controllers' `ref`.
x_r, y_r, theta_r = sp.symbols("x_r y_r theta_r", real=True)
v_r, omega_r, dv_r, domega_r = sp.symbols("v_r omega_r vdot_r omegadot_r", real=True)
REF: tuple[sp.Symbol, ...] = (x_r, y_r, theta_r, v_r, omega_r, dv_r, domega_r)
REF_NAMES: tuple[str, ...] = ("x_r", "y_r", "theta_r", "v_r", "omega_r", "vdot_r", "omegadot_r")
REF_UNITS: tuple[str, ...] = ("m", "m", "rad", "m/s", "rad/s", "m/s^2", "rad/s^2")


@dataclass(frozen=True)
class Gain:
    """One controller gain: symbol, default, unit, where it comes from."""

    name: str
    symbol: sp.Symbol
    default: float
    unit: str
    dim: Dim
    source: str
    positive: bool  # must be > 0 (the runtime and the generated C both check it)


# Gains that may be zero or negative: r1, r2 (the surface is checked by its zero dynamics
# instead), nominal_weight (0 or 1). k3 must be > 0: the kinematic law's V has (1 - cos e3)/k3^2.
_SIGNED_GAINS = ("r1", "r2", "nominal_weight")


def _g(name: str, latex: str, default: float, unit: str, dim: Dim, source: str) -> Gain:
    return Gain(name, sp.Symbol(latex, real=True), default, unit, dim, source,
                name not in _SIGNED_GAINS)


# Units make S1 = r1 S_v + r2 S_alpha a rate (rad/s): r1 in rad/m, r2 dimensionless.
GAINS: tuple[Gain, ...] = (
    _g("k1", "k_1", 0.2, "1/s", (0, 0, -1), "Section V"),
    _g("k2", "k_2", 0.3, "1/s", (0, 0, -1), "Section V"),
    _g("k3", "k_3", 0.75, "rad/m", (0, -1, 0), "Section V"),
    _g("k_alpha", "k_alpha", 2.0, "1/s", (0, 0, -1), "Section V (K_alpha of (9), (22))"),
    _g("r1", "r_1", 1.0, "rad/m", (0, -1, 0), "Section V"),
    _g("r2", "r_2", 0.35, "1", DIMLESS, "Section V"),
    _g("K_eta1", "K_eta1", 10.0, "rad/s^2", (0, 0, -2), "Section V (K_eta_omega1)"),
    _g("K_eta2", "K_eta2", 10.0, "1/s", (0, 0, -1), "Section V (K_eta_omega2)"),
    _g("K_s1", "K_s1", 10.0, "rad/s^2", (0, 0, -2), "Section V"),
    _g("K_s2", "K_s2", 10.0, "1/s", (0, 0, -1), "Section V"),
    _g("phi_eta", "phi_eta", 0.3, "rad/s", (0, 0, -1),
       "ours: boundary-layer width of sat(S_eta/phi_eta) replacing sgn (3.2.2.1); 0.3 chosen "
       "with the default sensors (the estimation study)"),
    _g("phi_s", "phi_s", 0.3, "rad/s", (0, 0, -1),
       "ours: boundary-layer width of sat(S1/phi_s) replacing sgn; 0.3 chosen with the default "
       "sensors (the estimation study)"),
    _g("eps_delta", "epsilon_Delta", 1e-4, "1/(kg m^2)", (-1, -2, 0),
       "ours: 1/Delta_p -> Delta_p/(Delta_p^2 + eps^2) (Delta_p = 0 only at |alpha| > 2 rad)"),
    _g("tau_max", "tau_max", 50.0, "N m", (1, 2, -2), "ours: per-wheel torque saturation"),
)
GAIN_SYMBOLS: tuple[sp.Symbol, ...] = tuple(gn.symbol for gn in GAINS)
(k1, k2, k3, k_alpha, r1, r2, K_eta1, K_eta2, K_s1, K_s2, phi_eta, phi_s, eps_delta,
 tau_max) = GAIN_SYMBOLS

# Intermediate quantities of the controllers (named as in the paper).
e1, e2, e3, ebar3 = sp.symbols("e_1 e_2 e_3 ebar_3", real=True)
phi2, phi3, dphi2, dphi3 = sp.symbols("phi_2 phi_3 phidot_2 phidot_3", real=True)
S_alpha, S_v, S1, S_eta = sp.symbols("S_alpha S_v S_1 S_eta", real=True)
# Opaque model entries, as the control laws name them: f21, f22, f23 and the per-wheel g's.
F21, F22, F23, G21, G22, G23 = sp.symbols("f_21 f_22 f_23 g_21 g_22 g_23", real=True)
# The switching function of a sliding surface: sgn(S) in the print, sat(S/phi) implemented.
sw_1, sw_eta = sp.symbols("sgn(S_1) sgn(S_eta)", real=True)

DIMENSIONS.update({gn.symbol: gn.dim for gn in GAINS})
DIMENSIONS.update(
    {
        x_r: (0, 1, 0), y_r: (0, 1, 0), theta_r: DIMLESS,
        v_r: (0, 1, -1), omega_r: (0, 0, -1), dv_r: (0, 1, -2), domega_r: (0, 0, -2),
        e1: (0, 1, 0), e2: (0, 1, 0), e3: DIMLESS, ebar3: DIMLESS,
        phi2: (0, 1, -1), phi3: (0, 0, -1), dphi2: (0, 1, -2), dphi3: (0, 0, -2),
        S_alpha: (0, 0, -1), S_v: (0, 1, -1), S1: (0, 0, -1), S_eta: (0, 0, -1),
        F21: (0, 0, -2), F22: (0, 1, -2), F23: (0, 0, -2),
        G21: (-1, -2, 0), G22: (-1, -1, 0), G23: (-1, -2, 0),
        sw_1: DIMLESS, sw_eta: DIMLESS,
    }
)


# --- Section IV: the FBFN-adaptive controller ---------------------------------------------------

# Gains of the adaptive controller beyond GAINS (its gain vector is GAINS + FBFN_GAINS).
FBFN_GAINS: tuple[Gain, ...] = (
    _g("lambda_Wp", "lambda_Wp", 0.04, "1", DIMLESS, "Section V"),
    _g("lambda_Cp", "lambda_Cp", 0.04, "1", DIMLESS, "Section V"),
    _g("lambda_wp", "lambda_omegap", 0.04, "1", DIMLESS, "Section V"),
    _g("lambda_Wy", "lambda_Wy", 0.01, "1", DIMLESS, "Section V"),
    _g("lambda_Cy", "lambda_Cy", 0.01, "1", DIMLESS, "Section V"),
    _g("lambda_wy", "lambda_omegay", 0.01, "1", DIMLESS, "Section V"),
    _g("dt", "T_s", 1e-3, "s", (0, 0, 1),
       "ours: control period of the discretised update laws (must equal the sampling period)"),
    _g("W_max", "W_max", 1000.0, "N m", DIMLESS, "ours: projection |W_i| <= W_max"),
    _g("c_max", "c_max", 3.0, "1", DIMLESS,
       "ours: projection |c_ij| <= c_max (centres in scaled input units)"),
    _g("width_min", "omega_min", 0.05, "1", DIMLESS, "ours: projection omega_i >= width_min > 0"),
    _g("width_max", "omega_max", 50.0, "1", DIMLESS, "ours: projection omega_i <= width_max"),
    _g("nominal_weight", "w_nom", 0.0, "1", DIMLESS,
       "ours: 0 = the paper (the FBFN replaces the model term); 1 = the FBFN learns only the "
       "residual on top of the nominal model"),
    _g("sigma_p1", "sigma_p1", 0.1, "rad", DIMLESS, "ours: input scale of f_p: alpha"),
    _g("sigma_p2", "sigma_p2", 0.5, "rad/s", (0, 0, -1), "ours: input scale of f_p: omega_alpha"),
    _g("sigma_p3", "sigma_p3", 0.5, "rad/s", (0, 0, -1), "ours: input scale of f_p: theta_dot"),
    _g("sigma_p4", "sigma_p4", 0.5, "m/s^2", (0, 1, -2), "ours: input scale of f_p: phi2_dot"),
    _g("sigma_y1", "sigma_y1", 0.1, "rad", DIMLESS, "ours: input scale of f_y: alpha"),
    _g("sigma_y2", "sigma_y2", 0.5, "rad/s", (0, 0, -1), "ours: input scale of f_y: omega_alpha"),
    _g("sigma_y3", "sigma_y3", 0.5, "rad/s", (0, 0, -1), "ours: input scale of f_y: theta_dot"),
    _g("sigma_y4", "sigma_y4", 0.5, "m/s", (0, 1, -1), "ours: input scale of f_y: v"),
    _g("sigma_y5", "sigma_y5", 0.5, "rad/s^2", (0, 0, -2), "ours: input scale of f_y: phi3_dot"),
)
FBFN_GAIN_SYMBOLS: tuple[sp.Symbol, ...] = tuple(gn.symbol for gn in FBFN_GAINS)
(lambda_Wp, lambda_Cp, lambda_wp, lambda_Wy, lambda_Cy, lambda_wy, T_s, W_max, c_max, width_min,
 width_max, nominal_weight) = FBFN_GAIN_SYMBOLS[:12]
SIGMA_P: tuple[sp.Symbol, ...] = FBFN_GAIN_SYMBOLS[12:16]
SIGMA_Y: tuple[sp.Symbol, ...] = FBFN_GAIN_SYMBOLS[16:21]
DIMENSIONS.update({gn.symbol: gn.dim for gn in FBFN_GAINS})

# Initial weights of the two networks (Section V) and the default number of rules (ours).
W0_P, W0_Y = 0.0012, 0.0077
N_RULES = 25


# --- Sensors and estimators (issue #10) ---------------------------------------------------------

# The IMU's position in the body frame from the axle midpoint (x forward, y left, z up the body).
m_x, m_y, m_z = sp.symbols("m_x m_y m_z", real=True)
IMU_MOUNT: tuple[sp.Symbol, ...] = (m_x, m_y, m_z)
DIMENSIONS.update({m_x: (0, 1, 0), m_y: (0, 1, 0), m_z: (0, 1, 0)})


def _setting(name: str, default: float, unit: str, dim: Dim, source: str, *,
             positive: bool = True, symbol: sp.Symbol | None = None) -> Gain:
    sym = symbol if symbol is not None else sp.Symbol(f"cfg_{name}", real=True)
    return Gain(name, sym, default, unit, dim, source, positive)


# What both estimators know of the sensors (the data sheet): the settings shared by their
# config vectors, in this order at the head of each.
_SENSOR_SETTINGS: tuple[Gain, ...] = (
    _setting("dt", 1e-3, "s", (0, 0, 1), "sampling period (the control period)"),
    _setting("m_x", 0.0, "m", (0, 1, 0), "IMU mount, body x (forward)", positive=False,
             symbol=m_x),
    _setting("m_y", 0.0, "m", (0, 1, 0), "IMU mount, body y (left)", positive=False,
             symbol=m_y),
    _setting("m_z", 0.10, "m", (0, 1, 0), "IMU mount, body z (up the body)", positive=False,
             symbol=m_z),
    _setting("gyro_noise", 8.7e-5, "rad/s/sqrt(Hz)", (0, 0, -1),
             "gyro white-noise density (MPU-6050: 0.005 deg/s/sqrt(Hz))"),
    _setting("accel_noise", 3.9e-3, "m/s^2/sqrt(Hz)", (0, 1, -2),
             "accelerometer white-noise density (MPU-6050: 400 ug/sqrt(Hz))"),
    _setting("enc_resolution", 3.0679615757712823e-3, "rad", DIMLESS,
             "one encoder count, 2 pi / counts_per_rev (2048)"),
)

# The full-scale ranges of the IMU (MPU-6050 at its widest: 2000 deg/s, 16 g): a sample with a
# component beyond them is out of range (saturated or a glitch) and is not fused (issue #20).
_RANGE_SETTINGS: tuple[Gain, ...] = (
    _setting("gyro_range", 34.9, "rad/s", (0, 0, -1),
             "gyro full-scale range: |gyro_i| beyond it rejects the gyro sample"),
    _setting("accel_range", 156.9, "m/s^2", (0, 1, -2),
             "accelerometer full-scale range: |accel_i| beyond it rejects the accel sample"),
)

# The odometry's geometry where it differs from p's R and b (a robot file's [odometry]
# radius_right, radius_left, half_track, calibrated: runtime/calibration): differences from p's,
# 0 = p's. Last in both estimators' config vectors.
ODOMETRY_SETTINGS: tuple[Gain, ...] = (
    _setting("d_radius_right", 0.0, "m", (0, 1, 0),
             "odometry: the right wheel's radius minus p's R ([odometry] radius_right - R)",
             positive=False),
    _setting("d_radius_left", 0.0, "m", (0, 1, 0),
             "odometry: the left wheel's radius minus p's R ([odometry] radius_left - R)",
             positive=False),
    _setting("d_half_track", 0.0, "m", (0, 1, 0),
             "odometry: the half-track minus p's b ([odometry] half_track - b)", positive=False),
)

# The EKF (derive/estimation/ekf.py): process noise of the model, the accelerometer model's
# error,
# the initial uncertainty. Defaults tuned in the study (runtime/studies/designs, README).
EKF_SETTINGS: tuple[Gain, ...] = (
    *_SENSOR_SETTINGS,
    _setting("q_pitch", 0.05, "rad/s^2/sqrt(Hz)", (0, 0, -2),
             "process noise density of omega_alpha_dot (model error)"),
    _setting("q_speed", 0.05, "m/s^2/sqrt(Hz)", (0, 1, -2),
             "process noise density of v_dot (model error)"),
    _setting("q_yaw", 0.5, "rad/s^2/sqrt(Hz)", (0, 0, -2),
             "process noise density of omega_dot (model error)"),
    _setting("q_slip", 1e-3, "rad/sqrt(s)", DIMLESS,
             "process noise density of the wheel angles relative to the body (slip)"),
    _setting("q_bias", 1e-4, "rad/s/sqrt(s)", (0, 0, -1),
             "gyro bias random-walk density the filter assumes"),
    _setting("q_dist", 1.0, "N m/sqrt(s)", (1, 2, -2),
             "random-walk density of the wheel torque disturbance d_tau"),
    _setting("q_accel_bias", 1e-3, "m/s^2/sqrt(s)", (0, 1, -2),
             "random-walk density of the forward accelerometer's bias b_ax"),
    _setting("accel_model", 0.05, "m/s^2", (0, 1, -2),
             "standard deviation of the accelerometer model's error (vibration, unmodelled)"),
    _setting("sigma0_alpha", 0.15, "rad", DIMLESS, "initial standard deviation of alpha"),
    _setting("sigma0_rate", 0.1, "rad/s", (0, 0, -1),
             "initial standard deviation of omega_alpha and omega"),
    _setting("sigma0_speed", 0.1, "m/s", (0, 1, -1), "initial standard deviation of v"),
    _setting("sigma0_bias", 0.02, "rad/s", (0, 0, -1),
             "initial standard deviation of each gyro bias"),
    _setting("sigma0_dist", 1.0, "N m", (1, 2, -2),
             "initial standard deviation of the wheel torque disturbance"),
    _setting("sigma0_accel_bias", 0.1, "m/s^2", (0, 1, -2),
             "initial standard deviation of the forward accelerometer's bias"),
    _setting("tau_bias_x", 2.0, "s", (0, 0, 1),
             "time constant of the roll-gyro bias low-pass (roll is not in the model)"),
    *_RANGE_SETTINGS,
    _setting("reject_limit", 25.0, "1", DIMLESS,
             "steps in a row with a rejected sample after which the EKF re-initialises "
             "itself (derive/estimation/robust.py)"),
    *ODOMETRY_SETTINGS,
    _setting("current_noise", 0.01, "A", DIMLESS,
             "standard deviation per sample of each motor current measurement ([sensors] "
             "current.noise)"),
)

# The complementary filter (derive/estimation/filters.py): fixed time constants and bandwidths.
CF_SETTINGS: tuple[Gain, ...] = (
    *_SENSOR_SETTINGS,
    _setting("tau_tilt", 0.3, "s", (0, 0, 1),
             "complementary filter time constant: gyro above 1/tau, accelerometer below"),
    _setting("tau_bias", 5.0, "s", (0, 0, 1),
             "time constant of the pitch/yaw gyro bias integrators"),
    _setting("wheel_bandwidth", 100.0, "rad/s", (0, 0, -1),
             "bandwidth of the encoder speed trackers (critically damped)"),
    _setting("tau_bias_x", 2.0, "s", (0, 0, 1),
             "time constant of the roll-gyro bias low-pass"),
    *_RANGE_SETTINGS,
    *ODOMETRY_SETTINGS,
)
