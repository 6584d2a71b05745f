"""The robot's model updated on a measured frequency response (issue 16): the fibre's Young's
modulus (or its length), its damping (one factor on Bse and Bbt together) and the tube's K and
b fitted by least squares so that the model's sampled response (ZOH at the sensors' rate, their
latency included: phrod.analysis.state_space.linearize) matches the measured one on the tip and
the tube sensors, weighted by the measurement's standard errors; standard errors, rank and the
identifiable verdicts as every other fit (phrod.identification.fits). SI inside.

What the response can tell: the first mode's frequency fixes sqrt(E) / L^2 (E and L together:
fit one of them; with both the fit reports the pair as not identifiable), its damping the
damping factor, the tube's response K and b (the force factor and the mass held: only
K / M, b / M and 1 / (M ff) are seen, so K and b are identifiable with M and ff known).
"""

from __future__ import annotations

import time
from typing import Dict, Optional, Sequence

import numpy as np

from ..analysis.state_space import linearize
from ..checks import check_number
from ..controllers import check_elements
from ..robot import Robot
from .fits import FitResult, fit_log_parameters, verdicts
from .frequency_response import FrequencyResponse, plant_first_mode

__all__ = [
    "UPDATE_PARAMETERS",
    "UPDATE_UNITS",
    "model_response",
    "robot_with",
    "update_comment",
    "update_model",
]

#: The parameters update_model may fit, and the robot-file key each changes.
UPDATE_PARAMETERS = {
    "youngs_modulus": ("rod", "youngs_modulus_pa"),
    "length": ("rod", "length_m"),
    "rod_damping_factor": ("rod", "damping (Bse and Bbt scaled together)"),
    "stiffness": ("actuator", "stiffness_n_per_m"),
    "damping": ("actuator", "damping_n_s_per_m"),
}
UPDATE_UNITS = {"youngs_modulus": "Pa", "length": "m", "rod_damping_factor": "1",
                "stiffness": "N/m", "damping": "N s/m"}
DEFAULT_UPDATE = ("youngs_modulus", "rod_damping_factor", "stiffness", "damping")


def robot_with(robot: Robot, values: Dict[str, float]) -> Robot:
    """``robot`` with the parameters of UPDATE_PARAMETERS set to ``values`` (the damping
    factor multiplies the robot's own Bse and Bbt), checked as a robot file."""
    changes: Dict[str, dict] = {}
    for name, value in values.items():
        if name not in UPDATE_PARAMETERS:
            raise ValueError(f"parameter {name!r} is unknown: use one of "
                             f"{sorted(UPDATE_PARAMETERS)}")
        section, key = UPDATE_PARAMETERS[name]
        if name == "rod_damping_factor":
            for matrix_key in ("damping_shear_extension_n_s_per_m2",
                               "damping_bending_torsion_n_s"):
                matrix = np.asarray(getattr(robot.rod, matrix_key), dtype=float) * float(value)
                changes.setdefault("rod", {})[matrix_key] = [list(map(float, row))
                                                             for row in matrix]
        else:
            changes.setdefault(section, {})[key] = float(value)
    return robot.updated(changes)


def _initial(robot: Robot, name: str) -> float:
    if name == "rod_damping_factor":
        return 1.0
    section, key = UPDATE_PARAMETERS[name]
    return float(getattr(getattr(robot, section), key))


def model_response(robot: Robot, response: FrequencyResponse, elements: int) -> tuple:
    """(tip, tube) of ``robot``'s sampled plant at the response's lines, complex, m/V: the
    zero-order-hold discretisation at the response's sample period T with its latency d,
    G(z) = z^-d sum_k (C v_k)(w_k B) (exp(lambda_k T) - 1) / lambda_k / (z - exp(lambda_k T))
    through the eigen-decomposition A = V diag(lambda) V^-1 of the continuous plant (exact for
    a diagonalisable A, as the rod's is; scipy's expm of the rod's stiff axial waves costs
    0.7 s at n = 10, this 10 ms)."""
    axis = response.axis
    model = linearize(robot, elements=elements, inputs=[f"voltage_{axis}"],
                      outputs=[f"tip_{axis}", f"tube_{axis}"])
    period = response.sample_period
    values, vectors = np.linalg.eig(model.A)
    left = model.C @ vectors
    right = np.linalg.solve(vectors, model.B)[:, 0]
    step = np.exp(values * period)
    with np.errstate(divide="ignore", invalid="ignore"):
        hold = np.where(np.abs(values * period) > 1e-12, (step - 1.0) / values, period)
    z = np.exp(1j * response.omega * period)
    terms = (right * hold)[None, :] / (z[:, None] - step[None, :])
    sampled = (terms @ left.T) * (z ** -response.latency_periods)[:, None]
    return sampled[:, 0], sampled[:, 1]


def update_model(response: FrequencyResponse, robot: Robot, *,
                 parameters: Sequence[str] = DEFAULT_UPDATE, elements: Optional[int] = None,
                 max_frequency_hz: Optional[float] = None,
                 initial: Optional[Dict[str, float]] = None) -> tuple:
    """(FitResult, updated Robot): ``parameters`` (names of UPDATE_PARAMETERS) of ``robot``
    fitted to ``response`` (lines up to ``max_frequency_hz``, default all), starting from the
    robot's values or ``initial`` (name -> value, e.g. initial_from_mode); the rod of
    ``elements`` elements (default the robot's). The updated robot has the fitted values
    whatever their verdict (read ``identifiable``)."""
    parameters = list(parameters)
    if not parameters:
        raise ValueError("parameters is empty: give at least one of "
                         f"{sorted(UPDATE_PARAMETERS)}")
    for name in parameters:
        if name not in UPDATE_PARAMETERS:
            raise ValueError(f"parameter {name!r} is unknown: use one of "
                             f"{sorted(UPDATE_PARAMETERS)}")
    if len(set(parameters)) != len(parameters):
        raise ValueError(f"parameters = {parameters} repeats a name")
    elements = check_elements(robot.rod.elements if elements is None else elements)
    chosen = np.ones(response.frequencies_hz.size, dtype=bool)
    if max_frequency_hz is not None:
        max_frequency_hz = check_number("max_frequency_hz", max_frequency_hz, "Hz", low=0.0,
                                        low_open=True)
        chosen = response.frequencies_hz <= max_frequency_hz
    if np.count_nonzero(chosen) < len(parameters) + 2:
        raise ValueError(f"max_frequency_hz = {max_frequency_hz} leaves "
                         f"{np.count_nonzero(chosen)} lines: too few for {len(parameters)} "
                         "parameters")
    measured = np.concatenate([response.tip[chosen], response.tube[chosen]])
    errors = np.concatenate([response.tip_standard_error[chosen],
                             response.tube_standard_error[chosen]])
    errors = np.maximum(errors, 1e-9 * np.abs(measured))
    start = {name: _initial(robot, name) for name in parameters}
    for name, value in (initial or {}).items():
        if name in start:
            start[name] = check_number(f"initial[{name!r}]", value, UPDATE_UNITS[name],
                                       low=0.0, low_open=True)
    initial = start
    evaluations = [0, 0.0]

    def predicted(values: Dict[str, float]) -> np.ndarray:
        started = time.perf_counter()
        tip, tube = model_response(robot_with(robot, values), response, elements)
        evaluations[0] += 1
        evaluations[1] += time.perf_counter() - started
        return np.concatenate([tip[chosen], tube[chosen]])

    def residual_of(values, _nuisance):
        difference = (predicted(values) - measured) / errors
        return np.concatenate([difference.real, difference.imag])

    started = time.perf_counter()
    solution, values, standard_errors, correlations, singular, rank, condition = \
        fit_log_parameters(parameters, initial, residual_of, max_nfev=200)
    fitted = dict(zip(parameters, values))
    final = predicted(fitted)
    before = predicted(initial)
    score = {
        "nrmse_before": float(np.linalg.norm(before - measured) / np.linalg.norm(measured)),
        "nrmse_after": float(np.linalg.norm(final - measured) / np.linalg.norm(measured)),
    }
    result = FitResult(**verdicts(parameters, values, standard_errors), correlations=correlations,
                       names=parameters, singular_values=singular, rank=rank,
                       condition_number=condition, nrmse=score,
                       evaluations=int(solution.nfev), simulations=evaluations[0],
                       wall_time_s=time.perf_counter() - started,
                       simulation_time_s=evaluations[1])
    return result, robot_with(robot, fitted)


def initial_from_mode(robot: Robot, mode, elements: int, axis: str = "x") -> Dict[str, float]:
    """A start for update_model from a fitted first mode (frequency_response.fit_first_mode):
    E scaled by (f_fit / f_model)^2 (f ~ sqrt(E)), the damping factor by zeta_fit / zeta_model
    (the rod's damping sets it), K = 1 / (force factor x static gain); b the robot's. Far from
    the model (a fibre 20 % longer: the first mode 30 % lower) the fit from the robot's own
    values can stop in a local minimum; from here it does not (benchmarks/ilc_robustness.py)."""
    model_hz, model_damping = plant_first_mode(robot, elements, axis)
    return {"youngs_modulus": robot.rod.youngs_modulus_pa * (mode.frequency_hz / model_hz) ** 2,
            "rod_damping_factor": mode.damping_ratio / model_damping,
            "stiffness": 1.0 / (robot.actuator.force_factor_v_per_n * mode.static_gain_m_per_v),
            "damping": robot.actuator.damping_n_s_per_m}


def update_comment(result: FitResult) -> str:
    """Comment lines for the updated robot file: each parameter with its standard error and
    verdict, the rank and the misfit before and after."""
    lines = ["# Updated on a measured frequency response (phrod rig frequency-response):"]
    for name in result.names:
        value, error = result.parameters[name], result.standard_errors[name]
        verdict = "identifiable" if result.identifiable[name] else "NOT identifiable"
        section, key = UPDATE_PARAMETERS[name]
        lines.append(f"#   {name} = {value:.9g} +- {error:.3g} {UPDATE_UNITS[name]} ({verdict})"
                     f" -> {section}.{key}")
    lines.append(f"#   rank {result.rank} of {len(result.names)}, condition "
                 f"{result.condition_number:.3g}")
    lines.append(f"#   response misfit (relative) {result.nrmse['nrmse_before']:.3e} before, "
                 f"{result.nrmse['nrmse_after']:.3e} after")
    return "\n".join(lines) + "\n"

