"""The simulator's motion, errors and raw readings against closed forms and the paper's numbers."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plpipe.core.kinematics import forward_kinematics, joint_positions, position_jacobian
from plpipe.errors import ConfigError, OutOfReachError
from plpipe.simulate import model as sim

DURATION_S = 20.0  # [s] the demo's length
RATE_HZ = 250.0  # [Hz] the demo's rate
MM = 1e-3  # [m]
UM = 1e-6  # [m]
FLOAT_SLACK = 1e-12  # [rad] rounding slack on angle comparisons
SETUP = sim.SimulationSetup()
NO_EXCITATION = dataclasses.replace(SETUP.weaving, excitation_y_m=0.0, excitation_phi_rad=0.0)


@pytest.fixture(scope="module")
def demo():
    return sim.simulate(SETUP, DURATION_S, RATE_HZ, seed=0)


def measured_angles(simulation, system):
    """Joint angles the log's reader computes from the absolute counts, on the system's clock."""
    counts = simulation.counts[system.name]
    return np.asarray(system.home_rad) + np.asarray(system.direction) * counts * system.encoder.resolution_rad


def motion_on_clock(simulation, name):
    """The truth at a system's own sample times."""
    return sim.true_motion(simulation.clock_t[name], simulation.setup, simulation.tracking)


def test_paper_encoder_resolutions():
    # Section IV-A: 360 / (1000 x 4 x 100) = 9.0e-4 deg, 360 / (300000 x 4) = 3.0e-4 deg
    assert math.degrees(SETUP.reference.encoder.resolution_rad) == pytest.approx(9.0e-4, rel=1e-12)
    for system in SETUP.passive:
        assert math.degrees(system.encoder.resolution_rad) == pytest.approx(3.0e-4, rel=1e-12)


def test_paper_geometry():
    # Table I and the issue: tool offsets -0.180 and +0.008 rad, elbow -1, weights 0.5 and 1
    manipulator, pl1, pl2 = SETUP.systems
    assert manipulator.links_m == (0.335, 0.4395, 0.25) and manipulator.base_m == (0.0, 0.0)
    assert pl1.links_m == (0.246, 0.681, 0.223) and pl1.base_m == (0.008, -0.025)
    assert pl2.links_m == (0.538, 0.364, 0.248) and pl2.base_m == (0.032, 0.0)
    assert (pl1.tool_angle_offset_rad, pl2.tool_angle_offset_rad) == (-0.180, 0.008)
    assert [s.elbow for s in SETUP.systems] == [-1, -1, -1]
    assert [s.weight for s in SETUP.systems] == [0.5, 1.0, 1.0]


@pytest.mark.parametrize(
    "t, x, y, phi",
    [
        (0.0, 0.444, 0.050, -math.pi / 2),
        (0.25, 0.464, 0.050, -math.pi / 2),
        (0.5, 0.444, 0.050, -math.pi / 2),
        (0.75, 0.424, 0.050, -math.pi / 2),
        (10.125, 0.444 + 0.020 * math.sin(2 * math.pi * 0.125), 0.050, -math.pi / 2),
    ],
)
def test_reference_is_eq29_without_excitation(t, x, y, phi):
    xr, yr, phir = sim.reference_pose(np.array([t]), NO_EXCITATION)
    assert xr[0] == pytest.approx(x, abs=1e-15)
    assert yr[0] == pytest.approx(y, abs=1e-15)
    assert phir[0] == pytest.approx(phi, abs=1e-15)


def test_excitation_adds_its_sines():
    weaving = SETUP.weaving
    t_y = 1.0 / (4.0 * weaving.excitation_y_hz)  # quarter period of the y excitation
    t_phi = 1.0 / (4.0 * weaving.excitation_phi_hz)
    _, y, _ = sim.reference_pose(np.array([t_y]), weaving)
    _, _, phi = sim.reference_pose(np.array([t_phi]), weaving)
    assert y[0] == pytest.approx(0.050 + 0.002, abs=1e-15)
    assert phi[0] == pytest.approx(-math.pi / 2 + 0.004, abs=1e-15)


@pytest.mark.parametrize(
    "theta, expected_torque",
    [
        # horizontal arm along +x: tau_1 = -g (M1 l1 + M2 (l1 + l2)), tau_2 = -g M2 l2
        ((0.0, 0.0), (-9.81 * (2.0 * 0.4 + 1.0 * 0.7), -9.81 * 1.0 * 0.3)),
        # pointing up: no lever arm, no torque
        ((math.pi / 2, 0.0), (0.0, 0.0)),
        # first link up, second along -x: the tip mass pulls counter-clockwise
        ((math.pi / 2, math.pi / 2), (9.81 * 1.0 * 0.3, 9.81 * 1.0 * 0.3)),
    ],
)
def test_gravity_deflection_closed_form(theta, expected_torque):
    chain = sim.SystemSetup("arm", (0.4, 0.3), (0.0, 0.0), sim.Encoder(1000), (0.0, 0.0), (1, 1), (0.0, 0.0)).chain
    model = sim.GravityDeflection(link_end_masses_kg=(2.0, 1.0), joint_stiffness_nm_per_rad=(500.0, 250.0))
    delta = sim.gravity_deflection(np.array([theta]), chain, model)
    np.testing.assert_allclose(delta[0], np.array(expected_torque) / [500.0, 250.0], rtol=0, atol=1e-15)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-math.pi, math.pi), min_size=3, max_size=3))
def test_gravity_torque_is_minus_gradient_of_potential(theta):
    # virtual work: tau_j = -dV/dtheta_j with V = g sum_m M_m Y_m, by central differences
    chain = SETUP.reference.chain
    model = SETUP.deflection
    theta = np.array([theta])
    masses = np.array(model.link_end_masses_kg)
    step = 1e-6  # [rad]
    gradient = []
    for j in range(3):
        offset = np.zeros(3)
        offset[j] = step
        up = joint_positions(theta + offset, chain.links_m)[0, 1:, 1]
        down = joint_positions(theta - offset, chain.links_m)[0, 1:, 1]
        gradient.append(sim.GRAVITY_M_PER_S2 * masses @ (up - down) / (2 * step))  # dV/dtheta_j
    torque = sim.gravity_deflection(theta, chain, model)[0] * np.array(model.joint_stiffness_nm_per_rad)
    np.testing.assert_allclose(torque, -np.array(gradient), rtol=0, atol=1e-7)


def test_true_pose_is_fk_of_every_chain(demo):
    truth = demo.truth
    for system in SETUP.systems:
        x, y, phi = forward_kinematics(truth.theta[system.name], system.links_m, system.base_m)
        np.testing.assert_allclose(x, truth.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(y, truth.y, rtol=0, atol=1e-12)
        np.testing.assert_allclose(phi, truth.phi + system.tool_angle_offset_rad, rtol=0, atol=1e-12)


def test_error_decomposition(demo):
    # true = sensed + deflection + homing for the manipulator; true = sensed + homing for a PL
    truth = demo.truth
    reference = SETUP.reference
    rebuilt = truth.sensed[reference.name] + truth.deflection + np.asarray(reference.homing_bias_rad)
    np.testing.assert_allclose(truth.theta[reference.name], rebuilt, rtol=0, atol=FLOAT_SLACK)
    for system in SETUP.passive:
        rebuilt = truth.sensed[system.name] + np.asarray(system.homing_bias_rad)
        np.testing.assert_allclose(truth.theta[system.name], rebuilt, rtol=0, atol=FLOAT_SLACK)


@pytest.mark.parametrize("name", ["manipulator", "pl1", "pl2"])
def test_counts_quantise_the_sensed_angle(demo, name):
    system = next(s for s in SETUP.systems if s.name == name)
    r = system.encoder.resolution_rad
    sensed = motion_on_clock(demo, name).sensed[name]
    error = measured_angles(demo, system) - sensed
    assert np.max(np.abs(error)) <= r / 2 + FLOAT_SLACK
    assert np.max(np.abs(error)) > 0.45 * r  # it really rounds (uniform error fills [-r/2, r/2])


def test_pl2_is_within_half_a_count_of_truth_plus_its_tiny_homing(demo):
    pl2 = SETUP.passive[1]
    r = pl2.encoder.resolution_rad
    homing = np.abs(pl2.homing_bias_rad)
    assert np.all(homing < r / 2)  # "nearly exact": a fraction of a count
    error = measured_angles(demo, pl2) - motion_on_clock(demo, "pl2").theta["pl2"]
    assert np.all(np.abs(error) <= r / 2 + homing + FLOAT_SLACK)


def test_manipulator_deflection_gives_table3_bias(demo):
    # Table III: the manipulator reads 50.00 mm, the truth is about 48.65 mm
    reference = SETUP.reference
    _, y_measured, _ = forward_kinematics(measured_angles(demo, reference), reference.links_m, reference.base_m)
    assert np.mean(y_measured) == pytest.approx(0.050, abs=5 * UM)
    assert np.mean(demo.truth.y) == pytest.approx(0.04865, abs=20 * UM)
    assert np.mean(y_measured - demo.truth.y) == pytest.approx(1.35 * MM, abs=0.05 * MM)
    assert np.all(demo.truth.deflection[:, :2] < 0)  # both lower joints sag


def test_pl1_homing_bias_gives_table3_bias(demo):
    # Table III: PL1 reads 48.40 mm against about 48.65 mm true; PL2 48.61, i.e. nearly exact
    offsets = {}
    for system in SETUP.passive:
        truth = motion_on_clock(demo, system.name)
        _, y, _ = forward_kinematics(measured_angles(demo, system), system.links_m, system.base_m)
        offsets[system.name] = np.mean(y - truth.y)
    assert offsets["pl1"] == pytest.approx(-0.25 * MM, abs=0.03 * MM)
    assert abs(offsets["pl2"]) < 1 * UM


def test_lasers_bracket_the_true_y(demo):
    truth = sim.true_motion(demo.laser_t, SETUP, demo.tracking)
    sensors = SETUP.laser.sensors
    y_seen = np.array([[s.y_at_zero_m] for s in sensors]) + np.array([[s.sign] for s in sensors]) * demo.laser_readings_m
    low, high = y_seen.min(axis=0), y_seen.max(axis=0)
    inside = (truth.y >= low) & (truth.y <= high)
    assert np.mean(inside) >= 0.999
    assert np.mean(high - low) == pytest.approx(0.6 * MM, abs=0.05 * MM)  # Table III: 48.35 .. 48.95
    assert np.min(high - low) > 0.3 * MM


def test_laser_face_geometry_without_noise():
    # face through the tip at angle psi: height under a beam at x_s is y + tan(psi) (x_s - x)
    laser = dataclasses.replace(SETUP.laser, noise_std_m=0.0)
    motion = sim.TrueMotion(
        x=np.array([0.444]), y=np.array([0.0487]), phi=np.array([-math.pi / 2 + 0.01]), theta={}, sensed={}, deflection=None
    )
    readings = sim.laser_readings(motion, laser, np.random.default_rng(0))
    psi = 0.01 + sim.LASER_FACE_TILT_RAD
    for sensor, reading in zip(laser.sensors, readings[:, 0]):
        face = 0.0487 + math.tan(psi) * (sensor.spot_x_m - 0.444)
        assert reading == pytest.approx(sensor.sign * (face - sensor.y_at_zero_m), abs=1e-15)


def test_clocks_span_the_reference_and_jitter_within_bounds(demo):
    t = demo.t
    assert t[0] == sim.REFERENCE_START_S and np.all(np.diff(t) > 0)
    np.testing.assert_allclose(np.diff(t), 1 / RATE_HZ, rtol=0, atol=1e-6)
    for times, clock in ((demo.clock_t["pl1"], SETUP.passive_clock), (demo.laser_t, SETUP.laser.clock)):
        assert times[0] <= t[0] and times[-1] >= t[-1]
        period = 1.0 / (clock.rate_ratio * RATE_HZ)
        steps = np.diff(times)
        assert np.all(steps >= (1 - clock.jitter) * period - 1e-6)
        assert np.all(steps <= (1 + clock.jitter) * period + 1e-6)
        assert np.std(steps) > 0.1 * clock.jitter * period  # there is jitter
    np.testing.assert_array_equal(demo.clock_t["pl1"], demo.clock_t["pl2"])  # one PL log


def test_tracking_error_rms():
    sines = sim.draw_sines(np.random.default_rng(0), SETUP.tracking, 3)
    values = sim.evaluate_sines(np.arange(0.0, 200.0, 1e-3), sines)
    np.testing.assert_allclose(np.sqrt(np.mean(values**2, axis=0)), sim.TRACKING_RMS_RAD, rtol=0.05)


def test_evaluate_sines_closed_form():
    sines = sim.Sines(amplitude=np.array([[2.0, 0.5]]), frequency_hz=np.array([[1.0, 3.0]]), phase_rad=np.array([[0.0, 1.0]]))
    t = np.array([0.1, 0.37])
    expected = 2.0 * np.sin(2 * math.pi * t) + 0.5 * np.sin(6 * math.pi * t + 1.0)
    np.testing.assert_allclose(sim.evaluate_sines(t, sines)[:, 0], expected, rtol=0, atol=1e-15)


def unwrap_reference(logged, bits):
    """A plain-Python reading of a B-bit log: first value two's complement, steps modulo 2**B."""
    modulus, half = 1 << bits, 1 << (bits - 1)
    value = ((int(logged[0]) + half) % modulus) - half
    out = [value]
    for previous, current in zip(logged[:-1], logged[1:]):
        value += ((int(current) - int(previous) + half) % modulus) - half
        out.append(value)
    return out


@settings(max_examples=50, deadline=None)
@given(
    bits=st.integers(4, 24),
    start=st.floats(-0.45, 0.45),  # round(start * 2 half) stays below half (0.49 rounded 7.5 up to 8 at 4 bits)
    steps=st.lists(st.floats(-0.45, 0.45), min_size=1, max_size=60),
)
def test_counter_register_unwraps_to_the_counts(bits, start, steps):
    half = 1 << (bits - 1)
    counts = np.cumsum(np.round(np.array([start, *steps]) * 2 * half)).astype(np.int64)  # first in range, small steps
    logged = sim.counter_register(counts, bits)
    assert np.all((logged >= 0) & (logged < 2 * half))
    assert unwrap_reference(logged, bits) == counts.tolist()


def test_demo_pl_counters_wrap_and_unwrap(demo):
    for system in SETUP.passive:
        bits = system.encoder.counter_bits
        logged = sim.counter_register(demo.counts[system.name], bits)
        for j in range(logged.shape[1]):
            assert unwrap_reference(logged[:, j], bits) == demo.counts[system.name][:, j].tolist()
    pl1_logged = sim.counter_register(demo.counts["pl1"], SETUP.passive[0].encoder.counter_bits)
    assert np.max(np.abs(np.diff(pl1_logged, axis=0))) > 1 << 15  # the log really wraps
    assert np.max(demo.counts["pl1"]) >= 1 << 15  # and the count leaves the 16-bit signed range


def test_counter_out_of_range_is_refused():
    far_home = tuple(h + 0.5 for h in sim.PL1_HOME_RAD)  # 0.5 rad = 95,000 counts > 2**15
    setup = dataclasses.replace(SETUP, passive=(dataclasses.replace(sim.PL1, home_rad=far_home), sim.PL2))
    with pytest.raises(ConfigError, match="pl1.counter_bits"):
        sim.simulate(setup, 1.0, 100.0, seed=0)


@pytest.mark.parametrize(
    "duration_s, rate_hz, where",
    [(0.0, 250.0, "duration"), (-1.0, 250.0, "duration"), (math.nan, 250.0, "duration"), (1.0, 0.0, "rate"), (1.0, math.inf, "rate"), (0.001, 250.0, "duration")],
)
def test_bad_duration_or_rate(duration_s, rate_hz, where):
    with pytest.raises(ConfigError) as error:
        sim.simulate(SETUP, duration_s, rate_hz, seed=0)
    assert error.value.where == where


@pytest.mark.parametrize(
    "change, where",
    [
        ({"passive_clock": sim.Clock(1.0, 0.0, 1.0)}, "passive_clock"),
        ({"passive_clock": sim.Clock(0.0, 0.0, 0.0)}, "passive_clock"),
        ({"reference_clock": sim.Clock(1.0, -1.0, 0.0)}, "reference_clock"),
    ],
)
def test_bad_clock(change, where):
    with pytest.raises(ConfigError) as error:
        sim.simulate(dataclasses.replace(SETUP, **change), 1.0, 100.0, seed=0)
    assert error.value.where == where


def test_unreachable_weaving_is_refused():
    setup = dataclasses.replace(SETUP, weaving=dataclasses.replace(SETUP.weaving, centre_x_m=1.2))
    with pytest.raises(OutOfReachError, match="manipulator"):
        sim.simulate(setup, 1.0, 100.0, seed=0)


def test_deterministic_by_seed(demo):
    again = sim.simulate(SETUP, DURATION_S, RATE_HZ, seed=0)
    other = sim.simulate(SETUP, DURATION_S, RATE_HZ, seed=1)
    np.testing.assert_array_equal(again.laser_readings_m, demo.laser_readings_m)
    np.testing.assert_array_equal(again.clock_t["pl1"], demo.clock_t["pl1"])
    for name in demo.counts:
        np.testing.assert_array_equal(again.counts[name], demo.counts[name])
    assert not np.array_equal(other.laser_readings_m, demo.laser_readings_m)
    assert not np.array_equal(other.clock_t["pl1"], demo.clock_t["pl1"])
    assert not np.array_equal(other.truth.theta["manipulator"], demo.truth.theta["manipulator"])


def consistency_information(simulation):
    """sum_t H_t^T H_t of Eq. 32 at the true postures, for the 9 joint biases."""
    truth = simulation.truth
    j0, j1, j2 = (position_jacobian(truth.theta[s.name], s.links_m) for s in SETUP.systems)
    zeros = np.zeros_like(j0)
    rows = np.concatenate([np.concatenate([j0, -j1, zeros], axis=2), np.concatenate([j0, zeros, -j2], axis=2)], axis=1)
    return np.einsum("nij,nik->jk", rows, rows)


def test_excitation_improves_the_conditioning_of_eq32(demo):
    still = sim.simulate(dataclasses.replace(SETUP, weaving=NO_EXCITATION), DURATION_S, RATE_HZ, seed=0)
    weakest_excited = np.linalg.eigvalsh(consistency_information(demo))[0]
    weakest_still = np.linalg.eigvalsh(consistency_information(still))[0]
    assert weakest_excited > 20 * weakest_still
