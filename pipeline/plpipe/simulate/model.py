"""Simulated weaving experiment of paper Section IV: true motion, injected errors, raw readings.

The model, per sample time t (every clock samples the same continuous motion):

1. The controller tracks the weaving reference of Eq. 29 (plus a small
   excitation in y and phi) using only the manipulator's encoders, so the
   manipulator's *sensed* joint angles are the inverse kinematics of the
   reference plus a small, smooth tracking error.
2. The manipulator's links and gears sag under gravity: its *true* joint
   angles are the sensed ones plus a posture-dependent deflection
   ``delta_j = tau_j / k_j`` (gravity torque of lumped masses over a joint
   stiffness), plus any homing bias. The true pose is the forward kinematics
   of the true angles; it sits about 1.35 mm below the reference (Table III).
3. The passive link systems (PL) do not deflect: their true joint angles are
   the inverse kinematics of the true pose (each with its tool angle offset),
   and they sense ``true - homing bias``.
4. Every encoder quantises: ``count = round(direction * (sensed - home) / r)``.
   A counter of B bits logs only the low B bits of the count.
5. Two laser displacement sensors look at a face on the tool that passes
   through the tip, tilted slightly; they hit it either side of the tip, so
   the true y lies between their two readings (Eq. 31, Fig. 8).

"Homing bias" and "deflection" are both stored as *true minus sensed* joint
angle [rad]: the correction of Eq. 35 that would remove them.

Pure numpy; the stage :mod:`plpipe.simulate.writer` writes the files.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np
from plpipe.core.ik import wrap_angle
from plpipe.core.kinematics import Chain, encoder_resolution, forward_kinematics, joint_positions
from plpipe.core.resolution import chain_joint_angles
from plpipe.errors import ConfigError
from plpipe.simulate.defaults import DEFAULT_BIAS_SCALE, Biases

# --- Paper set-up (Table I, Eq. 24, Eq. 29, Section IV-A) -------------------------------
WEAVING_CENTRE_X_M = 0.444  # [m] Eq. 29
WEAVING_AMPLITUDE_X_M = 0.020  # [m] Eq. 29
WEAVING_FREQUENCY_HZ = 1.0  # [Hz] Eq. 29: sin(2 pi t)
WEAVING_Y_M = 0.050  # [m] Eq. 29
WEAVING_PHI_RAD = -np.pi / 2.0  # [rad] Eq. 29
MANIPULATOR_LINKS_M = (0.335, 0.4395, 0.25)  # [m] Table I
PL1_LINKS_M = (0.246, 0.681, 0.223)  # [m] Table I
PL1_BASE_M = (0.008, -0.025)  # [m] Table I
PL2_LINKS_M = (0.538, 0.364, 0.248)  # [m] Table I
PL2_BASE_M = (0.032, 0.0)  # [m] Table I
PL1_TOOL_OFFSET_RAD = -0.180  # [rad] Table I: phi of PL1 (-1.751) minus the manipulator's (-1.571)
PL2_TOOL_OFFSET_RAD = 0.008  # [rad] Table I: -1.563 - (-1.571)
MANIPULATOR_WEIGHT = 0.5  # [1] n of Eq. 6 (Eq. 24)
MANIPULATOR_PULSES_PER_REV = 1000  # [pulse/rev] motor encoder, Section IV-A
MANIPULATOR_GEAR_RATIO = 100  # [1] Harmonic Drive, Section IV-A
PL_PULSES_PER_REV = 300_000  # [pulse/rev] Section IV-A
QUADRATURE = 4  # [1] 4-multiplication, Section IV-A
GRAVITY_M_PER_S2 = 9.81  # [m/s^2]

# --- Simulation design (chosen here; see the module docstring) ------------------------
EXCITATION_Y_M = 0.002  # [m] amplitude of the extra y motion
EXCITATION_Y_HZ = 0.35  # [Hz] 7 periods in 20 s: no posture repeats within 20 s of weaving
EXCITATION_PHI_RAD = 0.004  # [rad] amplitude of the extra posture motion
EXCITATION_PHI_HZ = 0.55  # [Hz] 11 periods in 20 s
MANIPULATOR_HOME_RAD = (1.55, -1.63, -1.49)  # [rad] joint angle at count 0, near the weaving posture
LINK_END_MASSES_KG = (2.0, 1.5, 1.0)  # [kg] motor + gear of joints 2 and 3, tool at the tip
JOINT_STIFFNESS_NM_PER_RAD = (7100.0, 7100.0, 7100.0)  # [N m/rad] gear + link, sized for ~1.35 mm sag
TRACKING_RMS_RAD = 2.0e-5  # [rad] rms tracking error of each manipulator joint (about 1.3 counts)
TRACKING_COMPONENTS = 4  # sines per joint
TRACKING_BAND_HZ = (2.0, 12.0)  # [Hz] frequency band of the tracking error
PL_COUNTER_BITS = 16  # hardware counters of the PLs: the log holds the low 16 bits
PL1_HOME_RAD = (2.35, -2.25, -1.95)  # [rad] homing marks of PL1
PL1_HOMING_BIAS_RAD = (2.9e-4, 1.9e-4, -1.5e-4)  # [rad] PL1 homed off its marks (Table III: -0.25 mm in y)
PL2_HOME_RAD = (1.33, -2.0, -0.89)  # [rad] homing marks of PL2
PL2_DIRECTION = (1, 1, -1)  # joint 3 encoder mounted the other way round
PL2_HOMING_BIAS_RAD = (1.0e-6, -1.5e-6, 0.5e-6)  # [rad] PL2 nearly exact: a fraction of a count
PL2_RLS_P0 = 1.0e-10  # [rad^2] prior variance of PL2's biases: pins the common offset
PASSIVE_RATE_RATIO = 0.96  # PL clock rate / reference rate
PASSIVE_START_S = 0.0021  # [s] PL logging starts before the first reference sample
PASSIVE_JITTER = 0.2  # sample-time jitter, fraction of the PL period
LASER_SPOTS_X_M = (0.419, 0.469)  # [m] where the two beams hit the tool face (the weaving range inside)
LASER_Y_AT_ZERO_M = (0.0480, 0.0495)  # [m] y at which each sensor reads zero
LASER_SIGNS = (1, -1)  # sensor 1 looks up, sensor 2 looks down
LASER_FACE_TILT_RAD = 0.015  # [rad] tilt of the measured face from square to the tool
LASER_NOISE_STD_M = 5.0e-6  # [m] reading noise of each sensor
LASER_RATE_RATIO = 0.5  # laser clock rate / reference rate
LASER_START_S = 0.0013  # [s] laser logging starts before the first reference sample
LASER_JITTER = 0.1  # fraction of the laser period
REFERENCE_START_S = 0.01  # [s] first reference sample; the PL and laser logs start before it
TIME_DECIMALS = 6  # timestamps are rounded to 1 us, then the motion is sampled at the rounded time
MIN_SAMPLES = 2  # every clock must log at least this many samples
REFERENCE_BIAS_SEED = 0  # the seed whose homing biases are the set-up's own (the shipped demo's)
BIAS_STREAM = 4  # spawn key of the homing-bias random stream; simulate() uses streams 0-3


@dataclass(frozen=True)
class Weaving:
    """Reference end-effector trajectory: Eq. 29 plus a small excitation.

    ``x = cx + ax sin(2 pi f t)``, ``y = y0 + ay sin(2 pi fy t)``,
    ``phi = phi0 + aphi sin(2 pi fphi t)``; with zero excitation this is Eq. 29.
    """

    centre_x_m: float = WEAVING_CENTRE_X_M
    amplitude_x_m: float = WEAVING_AMPLITUDE_X_M
    frequency_hz: float = WEAVING_FREQUENCY_HZ
    y_m: float = WEAVING_Y_M
    phi_rad: float = WEAVING_PHI_RAD
    excitation_y_m: float = EXCITATION_Y_M
    excitation_y_hz: float = EXCITATION_Y_HZ
    excitation_phi_rad: float = EXCITATION_PHI_RAD
    excitation_phi_hz: float = EXCITATION_PHI_HZ


@dataclass(frozen=True)
class Encoder:
    """Incremental encoder and its counter (Section IV-A)."""

    pulses_per_rev: int
    quadrature: int = QUADRATURE
    gear_ratio: int = 1
    counter_bits: int = 0

    @property
    def resolution_rad(self) -> float:
        """Joint-angle resolution r [rad/count]."""
        return encoder_resolution(self.pulses_per_rev, self.quadrature, self.gear_ratio)


@dataclass(frozen=True)
class SystemSetup:
    """One link system: geometry (Table I), encoders, homing and RLS prior.

    Attributes
    ----------
    name : str
        System name.
    links_m : tuple of float, length k
        Link lengths [m].
    base_m : (float, float)
        Base position [m].
    encoder : Encoder
        The encoder of every joint.
    home_rad : tuple of float, length k
        Joint angle at count 0 as the log's reader assumes it [rad].
    direction : tuple of int, length k
        Counting direction of each joint (+1 or -1).
    homing_bias_rad : tuple of float, length k
        True minus sensed joint angle: the counter was zeroed at
        ``home + homing_bias`` [rad].
    weight : float
        n of Eq. 6 [1].
    tool_angle_offset_rad : float
        This chain's last-link angle minus the reference's [rad].
    elbow : int
        Sign of theta_2.
    rls_p0 : float or None
        Prior variance of this chain's joint biases [rad^2]; None: the [rls] default.
    """

    name: str
    links_m: tuple[float, ...]
    base_m: tuple[float, float]
    encoder: Encoder
    home_rad: tuple[float, ...]
    direction: tuple[int, ...]
    homing_bias_rad: tuple[float, ...]
    weight: float = 1.0
    tool_angle_offset_rad: float = 0.0
    elbow: int = -1
    rls_p0: float | None = None

    @property
    def chain(self) -> Chain:
        """The geometry as the kinematics sees it."""
        return Chain(
            name=self.name,
            links_m=self.links_m,
            base_m=self.base_m,
            resolution_rad=self.encoder.resolution_rad,
            weight=self.weight,
            tool_angle_offset_rad=self.tool_angle_offset_rad,
            elbow=self.elbow,
        )


@dataclass(frozen=True)
class GravityDeflection:
    """Joint deflection of the reference chain under gravity.

    ``delta_j = tau_j / k_j`` with the gravity torque of point masses at the
    link ends, ``tau_j = -g sum_{m >= j} M_m (X_m - X_{j-1})`` (X: horizontal
    position of a link end, X_{j-1}: of joint j).
    """

    link_end_masses_kg: tuple[float, ...] = LINK_END_MASSES_KG
    joint_stiffness_nm_per_rad: tuple[float, ...] = JOINT_STIFFNESS_NM_PER_RAD


@dataclass(frozen=True)
class Tracking:
    """Tracking error of the controller: a sum of sines per joint with random frequency and phase."""

    rms_rad: float = TRACKING_RMS_RAD
    components: int = TRACKING_COMPONENTS
    band_hz: tuple[float, float] = TRACKING_BAND_HZ


@dataclass(frozen=True)
class Clock:
    """A logger's sampling clock relative to the reference one.

    Sample k is taken at ``start_s + (k + u_k) / (rate_ratio * rate_hz)``,
    ``u_k`` uniform in ``[0, jitter)``, rounded to ``TIME_DECIMALS``.
    """

    rate_ratio: float = 1.0
    start_s: float = 0.0
    jitter: float = 0.0


@dataclass(frozen=True)
class LaserSensorSetup:
    """One laser sensor: the x where its beam hits the face, and ``y = y_at_zero_m + sign * reading``."""

    spot_x_m: float
    y_at_zero_m: float
    sign: int = 1


@dataclass(frozen=True)
class LaserSetup:
    """Two or more laser sensors looking at a flat face through the tool tip (Fig. 8).

    The face's absolute angle is ``phi + face_angle_to_tool_rad``.
    """

    sensors: tuple[LaserSensorSetup, ...] = tuple(
        LaserSensorSetup(x, y0, sign) for x, y0, sign in zip(LASER_SPOTS_X_M, LASER_Y_AT_ZERO_M, LASER_SIGNS)
    )
    face_angle_to_tool_rad: float = np.pi / 2.0 + LASER_FACE_TILT_RAD
    noise_std_m: float = LASER_NOISE_STD_M
    clock: Clock = Clock(LASER_RATE_RATIO, LASER_START_S, LASER_JITTER)


MANIPULATOR = SystemSetup(
    name="manipulator",
    links_m=MANIPULATOR_LINKS_M,
    base_m=(0.0, 0.0),
    encoder=Encoder(MANIPULATOR_PULSES_PER_REV, gear_ratio=MANIPULATOR_GEAR_RATIO),
    home_rad=MANIPULATOR_HOME_RAD,
    direction=(1, 1, 1),
    homing_bias_rad=(0.0, 0.0, 0.0),
    weight=MANIPULATOR_WEIGHT,
)
PL1 = SystemSetup(
    name="pl1",
    links_m=PL1_LINKS_M,
    base_m=PL1_BASE_M,
    encoder=Encoder(PL_PULSES_PER_REV, counter_bits=PL_COUNTER_BITS),
    home_rad=PL1_HOME_RAD,
    direction=(1, 1, 1),
    homing_bias_rad=PL1_HOMING_BIAS_RAD,
    tool_angle_offset_rad=PL1_TOOL_OFFSET_RAD,
)
PL2 = SystemSetup(
    name="pl2",
    links_m=PL2_LINKS_M,
    base_m=PL2_BASE_M,
    encoder=Encoder(PL_PULSES_PER_REV, counter_bits=PL_COUNTER_BITS),
    home_rad=PL2_HOME_RAD,
    direction=PL2_DIRECTION,
    homing_bias_rad=PL2_HOMING_BIAS_RAD,
    tool_angle_offset_rad=PL2_TOOL_OFFSET_RAD,
    rls_p0=PL2_RLS_P0,
)


@dataclass(frozen=True)
class SimulationSetup:
    """The whole simulated experiment; the defaults are the paper's set-up.

    Attributes
    ----------
    reference : SystemSetup
        The manipulator (driven, deflects, logged on the reference clock).
    reference_clock : Clock
        Clock of the reference log; its samples are the timeline.
    passive : tuple of SystemSetup
        The passive link systems, logged together on ``passive_clock``.
    passive_clock : Clock
        Clock of the PL log.
    weaving : Weaving
        Reference trajectory.
    deflection : GravityDeflection
        Deflection of the reference chain.
    tracking : Tracking
        Tracking error of the reference chain.
    laser : LaserSetup
        The laser sensors and their clock.
    """

    reference: SystemSetup = MANIPULATOR
    reference_clock: Clock = Clock(1.0, REFERENCE_START_S, 0.0)
    passive: tuple[SystemSetup, ...] = (PL1, PL2)
    passive_clock: Clock = Clock(PASSIVE_RATE_RATIO, PASSIVE_START_S, PASSIVE_JITTER)
    weaving: Weaving = Weaving()
    deflection: GravityDeflection = GravityDeflection()
    tracking: Tracking = Tracking()
    laser: LaserSetup = LaserSetup()

    @property
    def systems(self) -> tuple[SystemSetup, ...]:
        """All systems, the reference first."""
        return (self.reference, *self.passive)


@dataclass(frozen=True)
class Sines:
    """Sum of sines per channel: ``sum_q a_cq sin(2 pi f_cq t + p_cq)``; arrays of shape (channels, q)."""

    amplitude: np.ndarray
    frequency_hz: np.ndarray
    phase_rad: np.ndarray


@dataclass(frozen=True)
class TrueMotion:
    """The continuous motion sampled at some times.

    Attributes
    ----------
    x, y, phi : ndarray, shape (n,)
        True end-effector pose [m, m, rad] (phi of the reference chain).
    theta : mapping of str to ndarray, shape (n, k)
        True joint angles of every system [rad].
    sensed : mapping of str to ndarray, shape (n, k)
        Joint angles each encoder senses before quantisation [rad].
    deflection : ndarray, shape (n, k)
        Deflection of the reference chain, true minus sensed less homing [rad].
    """

    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    theta: Mapping[str, np.ndarray]
    sensed: Mapping[str, np.ndarray]
    deflection: np.ndarray


@dataclass(frozen=True)
class Simulation:
    """Everything a simulated experiment logs, and the truth behind it.

    Attributes
    ----------
    setup : SimulationSetup
    t : ndarray, shape (n,)
        Reference timeline [s].
    truth : TrueMotion
        The motion on the reference timeline.
    counts : mapping of str to ndarray of int64, shape (n_i, k)
        Absolute encoder counts of each system on its own clock [count].
    clock_t : mapping of str to ndarray, shape (n_i,)
        Sample times of each system's log [s] (the reference's is ``t``).
    laser_t : ndarray, shape (l,)
        Sample times of the laser log [s].
    laser_readings_m : ndarray, shape (s, l)
        Raw reading of each sensor [m].
    tracking : Sines
        The drawn tracking error; ``true_motion(times, setup, tracking)``
        gives the truth on any clock.
    """

    setup: SimulationSetup
    t: np.ndarray
    truth: TrueMotion
    counts: Mapping[str, np.ndarray]
    clock_t: Mapping[str, np.ndarray]
    laser_t: np.ndarray
    laser_readings_m: np.ndarray = field(repr=False)
    tracking: Sines = field(repr=False)


def reference_pose(t: np.ndarray, weaving: Weaving) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference end-effector pose: the weaving of Eq. 29 plus the excitation.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time [s].
    weaving : Weaving
        Trajectory parameters.

    Returns
    -------
    x, y : ndarray, shape (n,)
        Reference position [m].
    phi : ndarray, shape (n,)
        Reference posture angle [rad].
    """
    t = np.asarray(t, dtype=float)
    x = weaving.centre_x_m + weaving.amplitude_x_m * np.sin(2.0 * np.pi * weaving.frequency_hz * t)  # Eq. 29
    y = weaving.y_m + weaving.excitation_y_m * np.sin(2.0 * np.pi * weaving.excitation_y_hz * t)
    phi = weaving.phi_rad + weaving.excitation_phi_rad * np.sin(2.0 * np.pi * weaving.excitation_phi_hz * t)
    return x, y, phi


def draw_sines(rng: np.random.Generator, tracking: Tracking, channels: int) -> Sines:
    """Random sines with rms ``tracking.rms_rad`` per channel (frequencies uniform in the band).

    Parameters
    ----------
    rng : numpy.random.Generator
    tracking : Tracking
    channels : int
        Number of joints.

    Returns
    -------
    Sines
        Arrays of shape (channels, tracking.components).
    """
    shape = (channels, tracking.components)
    amplitude = tracking.rms_rad * np.sqrt(2.0 / tracking.components)  # rms of q sines of amplitude a: a sqrt(q/2)
    return Sines(
        amplitude=np.full(shape, amplitude),
        frequency_hz=rng.uniform(*tracking.band_hz, size=shape),
        phase_rad=rng.uniform(0.0, 2.0 * np.pi, size=shape),
    )


def evaluate_sines(t: np.ndarray, sines: Sines) -> np.ndarray:
    """Value of every channel's sum of sines.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time [s].
    sines : Sines
        Arrays of shape (channels, q).

    Returns
    -------
    ndarray, shape (n, channels)
    """
    arguments = 2.0 * np.pi * sines.frequency_hz * np.asarray(t, dtype=float)[:, None, None] + sines.phase_rad
    return np.sum(sines.amplitude * np.sin(arguments), axis=-1)


def gravity_deflection(theta: np.ndarray, chain: Chain, deflection: GravityDeflection) -> np.ndarray:
    """Joint deflection under the gravity torque of point masses at the link ends.

    Parameters
    ----------
    theta : ndarray, shape (n, k)
        Joint angles [rad].
    chain : Chain
        Geometry of the chain.
    deflection : GravityDeflection
        Masses [kg] and joint stiffnesses [N m/rad].

    Returns
    -------
    ndarray, shape (n, k)
        ``delta_j = tau_j / k_j`` [rad]; negative (sagging) for masses at +x of a joint.
    """
    points = joint_positions(theta, chain.links_m, chain.base_m, chain.base_angle_rad)
    pivot_x = points[..., :-1, 0]  # X_{j-1}: joint j
    end_x = points[..., 1:, 0]  # X_m: end of link m
    masses = np.asarray(deflection.link_end_masses_kg, dtype=float)
    outboard_moment = np.flip(np.cumsum(np.flip(masses * end_x, -1), -1), -1)  # sum_{m>=j} M_m X_m
    outboard_mass = np.flip(np.cumsum(np.flip(masses)))  # sum_{m>=j} M_m
    torque = -GRAVITY_M_PER_S2 * (outboard_moment - outboard_mass * pivot_x)  # tau_j [N m]
    return torque / np.asarray(deflection.joint_stiffness_nm_per_rad, dtype=float)  # delta_j = tau_j / k_j


def clock_times(clock: Clock, rate_hz: float, count: int, rng: np.random.Generator | None) -> np.ndarray:
    """Sample times of a logger: ``start + (k + u_k) / rate``, u_k uniform in [0, jitter).

    Parameters
    ----------
    clock : Clock
        Rate ratio, start and jitter of this logger.
    rate_hz : float
        Reference sampling rate [Hz].
    count : int
        Number of samples.
    rng : numpy.random.Generator or None
        Source of the jitter (unused when the clock has none).

    Returns
    -------
    ndarray, shape (count,)
        Strictly increasing times [s], rounded to ``TIME_DECIMALS``.
    """
    rate = clock.rate_ratio * rate_hz  # [Hz]
    jitter = clock.jitter * rng.random(count) if clock.jitter > 0.0 else np.zeros(count)
    return np.round(clock.start_s + (np.arange(count) + jitter) / rate, TIME_DECIMALS)


def reference_samples(duration_s: float, rate_hz: float, clock: Clock) -> int:
    """Number of reference samples, ``round(duration * rate)``."""
    return int(round(duration_s * rate_hz * clock.rate_ratio))


def samples_to_cover(clock: Clock, rate_hz: float, until_s: float) -> int:
    """Number of samples a logger takes from its start until at least ``until_s`` [s]."""
    return int(np.ceil((until_s - clock.start_s) * clock.rate_ratio * rate_hz)) + 1


def encoder_counts(sensed: np.ndarray, system: SystemSetup) -> np.ndarray:
    """Quantised encoder counts: ``round(direction * (sensed - home) / r)``.

    Parameters
    ----------
    sensed : ndarray, shape (n, k)
        Joint angles the encoders sense [rad].
    system : SystemSetup
        Home angles, directions and resolution.

    Returns
    -------
    ndarray of int64, shape (n, k)
        Absolute counts [count].
    """
    travel = wrap_angle(sensed - np.asarray(system.home_rad))  # angle from home, in (-pi, pi] [rad]
    return np.rint(np.asarray(system.direction) * travel / system.encoder.resolution_rad).astype(np.int64)


def counter_register(counts: np.ndarray, counter_bits: int) -> np.ndarray:
    """What a B-bit counter logs: the low B bits of the count, as an unsigned number.

    Parameters
    ----------
    counts : ndarray of int64
        Absolute counts [count].
    counter_bits : int
        B; 0 logs the absolute count.

    Returns
    -------
    ndarray of int64
        ``counts mod 2**B`` in [0, 2**B), or ``counts`` when B = 0.
    """
    counts = np.asarray(counts, dtype=np.int64)
    if counter_bits == 0:
        return counts
    return np.mod(counts, np.int64(1) << counter_bits)


def check_counter_range(counts: np.ndarray, system: SystemSetup) -> None:
    """Refuse counts a B-bit log cannot represent unambiguously.

    The reader takes the first logged value as a B-bit two's-complement number
    and each step modulo 2**B, so the first count must lie in
    [-2**(B-1), 2**(B-1)) and every step must be shorter than 2**(B-1).

    Raises
    ------
    ConfigError
        Naming the system's ``counter_bits``.
    """
    bits = system.encoder.counter_bits
    if bits == 0:
        return
    half = 1 << (bits - 1)
    first_ok = np.all((counts[0] >= -half) & (counts[0] < half))
    steps_ok = np.all(np.abs(np.diff(counts, axis=0)) < half)
    if not (first_ok and steps_ok):
        raise ConfigError(
            f"counts of system '{system.name}' do not fit a {bits}-bit counter log "
            f"(first counts {counts[0].tolist()}, largest step {int(np.abs(np.diff(counts, axis=0)).max(initial=0))})",
            where=f"{system.name}.counter_bits",
        )


def true_motion(t: np.ndarray, setup: SimulationSetup, tracking: Sines) -> TrueMotion:
    """The true motion and what every encoder senses, at times ``t``.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    setup : SimulationSetup
    tracking : Sines
        The drawn tracking error of the reference chain, one channel per joint.

    Returns
    -------
    TrueMotion
    """
    reference = setup.reference
    x_ref, y_ref, phi_ref = reference_pose(t, setup.weaving)
    sensed_ref = chain_joint_angles(reference.chain, x_ref, y_ref, phi_ref) + evaluate_sines(t, tracking)
    deflection = gravity_deflection(sensed_ref, reference.chain, setup.deflection)
    theta_ref = sensed_ref + deflection + np.asarray(reference.homing_bias_rad)  # true = sensed + delta + homing
    x, y, phi = forward_kinematics(theta_ref, reference.links_m, reference.base_m)
    theta = {reference.name: theta_ref}
    sensed = {reference.name: sensed_ref}
    for system in setup.passive:
        theta[system.name] = chain_joint_angles(system.chain, x, y, phi)  # PLs follow the true pose
        sensed[system.name] = theta[system.name] - np.asarray(system.homing_bias_rad)  # sensed = true - homing
    return TrueMotion(x=x, y=y, phi=phi, theta=theta, sensed=sensed, deflection=deflection)


def laser_readings(motion: TrueMotion, laser: LaserSetup, rng: np.random.Generator) -> np.ndarray:
    """Raw readings of the laser sensors looking at the tilted tool face (Fig. 8).

    The face passes through the tip with absolute angle ``psi = phi +
    face_angle_to_tool``; at a beam's x it is at ``y + tan(psi) (x_spot - x)``,
    and the sensor reads ``sign * (y_face - y_at_zero) + noise``.

    Parameters
    ----------
    motion : TrueMotion
        True pose at the laser's sample times.
    laser : LaserSetup
    rng : numpy.random.Generator
        Source of the reading noise.

    Returns
    -------
    ndarray, shape (s, l)
        Reading of each sensor [m].
    """
    spot_x = np.array([s.spot_x_m for s in laser.sensors])[:, None]
    y_at_zero = np.array([s.y_at_zero_m for s in laser.sensors])[:, None]
    sign = np.array([s.sign for s in laser.sensors])[:, None]
    slope = np.tan(motion.phi + laser.face_angle_to_tool_rad)  # dy/dx of the face [1]
    y_face = motion.y + slope * (spot_x - motion.x)  # face height under each beam [m]
    noise = rng.normal(0.0, laser.noise_std_m, size=y_face.shape)
    return sign * (y_face - y_at_zero) + noise  # y = y_at_zero + sign * reading


def seeded_biases(setup: SimulationSetup, seed: int, biases: Biases = Biases.DRAWN, scale: float = DEFAULT_BIAS_SCALE) -> SimulationSetup:
    """The set-up with every system's homing biases chosen by ``biases`` and multiplied by ``scale``.

    With :attr:`Biases.DRAWN` and a seed other than ``REFERENCE_BIAS_SEED``,
    system s's biases are drawn as ``sigma_s z``, ``z ~ N(0, I_k)``, where
    ``sigma_s`` is the root mean square of its own homing biases (so PL1's
    are of the size of the demo's, PL2 stays nearly exact and a chain without
    a bias keeps none). The draw uses a random stream of its own
    (``BIAS_STREAM``): the tracking error, clock jitter and laser noise of a
    seed are the same whatever the biases.

    Parameters
    ----------
    setup : SimulationSetup
        The set-up; its homing biases give each system's bias size [rad].
    seed : int
        The simulation's seed.
    biases : Biases
        Drawn from the seed, or the set-up's own.
    scale : float
        Factor applied to every homing bias [1]; 0 removes them.

    Returns
    -------
    SimulationSetup
        ``setup`` with each system's ``homing_bias_rad`` replaced [rad].

    Raises
    ------
    ConfigError
        ``scale`` negative or not finite.
    """
    if not (np.isfinite(scale) and scale >= 0.0):
        raise ConfigError(f"bias scale must be a finite number >= 0, got {scale!r}", where="bias-scale")
    reference = [np.asarray(s.homing_bias_rad, dtype=float) for s in setup.systems]
    if biases is Biases.DRAWN and seed != REFERENCE_BIAS_SEED:
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(BIAS_STREAM,)))
        sizes = np.concatenate([np.full(b.size, np.sqrt(np.mean(b**2))) for b in reference])
        drawn = sizes * rng.standard_normal(sizes.size)
        reference = np.split(drawn, np.cumsum([b.size for b in reference])[:-1])
    systems = [replace(s, homing_bias_rad=tuple(float(v) for v in scale * b + 0.0)) for s, b in zip(setup.systems, reference)]  # + 0.0: no -0.0
    return replace(setup, reference=systems[0], passive=tuple(systems[1:]))


def _check_run(duration_s: float, rate_hz: float, setup: SimulationSetup) -> None:
    """Refuse a duration, rate or clock that cannot make a log."""
    if not (np.isfinite(duration_s) and duration_s > 0.0):
        raise ConfigError(f"duration must be a positive number of seconds, got {duration_s!r}", where="duration")
    if not (np.isfinite(rate_hz) and rate_hz > 0.0):
        raise ConfigError(f"rate must be a positive number of hertz, got {rate_hz!r}", where="rate")
    clocks = {"reference_clock": setup.reference_clock, "passive_clock": setup.passive_clock, "laser.clock": setup.laser.clock}
    for key, clock in clocks.items():
        if not (clock.rate_ratio > 0.0 and 0.0 <= clock.jitter < 1.0 and clock.start_s >= 0.0):
            raise ConfigError(f"clock needs rate_ratio > 0, 0 <= jitter < 1, start_s >= 0, got {clock}", where=key)
    if reference_samples(duration_s, rate_hz, setup.reference_clock) < MIN_SAMPLES:
        raise ConfigError(f"{duration_s} s at {rate_hz} Hz gives fewer than {MIN_SAMPLES} samples", where="duration")


def simulate(setup: SimulationSetup, duration_s: float, rate_hz: float, seed: int) -> Simulation:
    """Simulate one experiment: true motion, errors, encoder counts and laser readings.

    Parameters
    ----------
    setup : SimulationSetup
        The set-up (defaults: the paper's).
    duration_s : float
        Length of the reference log [s].
    rate_hz : float
        Sampling rate of the reference encoders [Hz].
    seed : int
        Seed of the tracking error, the clock jitter and the laser noise.

    Returns
    -------
    Simulation

    Raises
    ------
    ConfigError
        Bad duration, rate or clocks, or counts that overflow a counter log.
    OutOfReachError
        The motion leaves some chain's reach.
    """
    _check_run(duration_s, rate_hz, setup)
    tracking_rng, passive_rng, laser_clock_rng, laser_noise_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4)
    )
    tracking = draw_sines(tracking_rng, setup.tracking, setup.reference.chain.n_joints)
    t = clock_times(setup.reference_clock, rate_hz, reference_samples(duration_s, rate_hz, setup.reference_clock), None)
    truth = true_motion(t, setup, tracking)
    passive_count = samples_to_cover(setup.passive_clock, rate_hz, t[-1])
    passive_t = clock_times(setup.passive_clock, rate_hz, passive_count, passive_rng)
    passive_motion = true_motion(passive_t, setup, tracking)
    counts = {setup.reference.name: encoder_counts(truth.sensed[setup.reference.name], setup.reference)}
    clock_t = {setup.reference.name: t}
    for system in setup.passive:
        counts[system.name] = encoder_counts(passive_motion.sensed[system.name], system)
        clock_t[system.name] = passive_t
    for system in setup.systems:
        check_counter_range(counts[system.name], system)
    laser_count = samples_to_cover(setup.laser.clock, rate_hz, t[-1])
    laser_t = clock_times(setup.laser.clock, rate_hz, laser_count, laser_clock_rng)
    readings = laser_readings(true_motion(laser_t, setup, tracking), setup.laser, laser_noise_rng)
    return Simulation(setup, t, truth, counts, clock_t, laser_t, readings, tracking)
