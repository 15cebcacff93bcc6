"""The controller's settings: one frozen dataclass, light to import (no compiled kernels).

Every setting is declared once, with :func:`setting` (:func:`pam_axis.fields.declare`): its default, accepted
range and unit; a setting that scenario files may set also declares its file key (SI, unit-suffixed) and the
range a file may ask for, and a setting that sweeps may vary its place among the sweep variations. The
``[controller]`` table of a scenario (:class:`pam_axis.scenarios.schema.scenario.ControllerSpec`) and the
controller variations of a sweep (:mod:`pam_axis.scenarios.sweeps.variations`) are derived from these
declarations.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from pam_axis.errors import InputError
from pam_axis.fields import Style, check_fields, declare, field_spec
from pam_axis.validation import Bounds

__all__ = ["METHODS", "ControllerConfig", "FileKey", "file_keys", "setting"]

#: The NMPC methods: the paper's end-point Newton step and the stage-cost real-time iteration.
METHODS = ("paper", "rti")


def setting(
    default: Any,
    kind: str,
    bounds: Bounds = Bounds(),  # noqa: B008 - frozen, shared safely
    *,
    length: int = 0,
    key: str = "",
    key_range: tuple[float, float] | None = None,
    sweep: int = 0,
    doc: str = "",
) -> Any:
    """Declare a controller setting: a thin form of :func:`pam_axis.fields.declare`.

    Parameters
    ----------
    default : Any
        The default value.
    kind : str
        ``"float"``, ``"int"``, ``"bool"``, ``"str"`` (one of ``bounds.choices``) or ``"floats"``
        (``length`` numbers, each in ``bounds``).
    bounds : Bounds, optional
        The accepted values and their unit.
    length : int, optional
        The number of values of a ``"floats"`` setting.
    key : str, optional
        The setting's key in a scenario's ``[controller]`` table ("": not settable from a file).
    key_range : tuple[float, float], optional
        The closed range a file may ask for (default: ``bounds``).
    sweep : int, optional
        Position among the controller variations of a sweep (0: not a sweep variation).
    doc : str, optional
        What the key means (shown where the file keys are listed).
    """
    return declare(default, kind, bounds, length=length, key=key, key_range=key_range, sweep=sweep, doc=doc)


#: How the settings report a bad value: ``ControllerConfig.horizon = 1 is out of range: must be >= 2``.
CONFIG_STYLE = Style(show_unit=True)


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the controller (SI).

    Attributes
    ----------
    sample_time : float
        t_s, s.
    horizon : int
        M; T_P = M t_s (eq. 9).
    iterations : int
        Newton iterations per sample (the paper: 1).
    observer : bool
        Disturbance observer and its compensation on/off.
    observer_gain : float
        h_1, N m s (negative; docs/parameters.md advises -300..-1000). Default -800 (error time
        constant J / 800 = 14 ms at the centre): on the twin's paper trajectory it gave steady errors of
        0.12 mm (18 kg) and 0.15 mm (43 kg) against 0.17 mm and 0.24 mm with -500.
    max_halvings : int
        Armijo halvings of eta from 1.
    armijo_sigma : float
        Sufficient-decrease constant of the Armijo test.
    cond_max : float
        Bound on the Cholesky condition estimate of S beyond which the step is solved by QR/SVD.
    input_scale : float
        u scaling inside the NMPC, Pa m^3/s (inputs of order one).
    error_scales : tuple[float, float, float, float]
        Per-state scales of e_M (rad, rad/s, Pa, Pa); the weights are their inverses (default
        1 mrad, 10 mrad/s, 0.1 bar, 0.1 bar).
    project_inputs : bool
        Project inputs onto what the nominal valve can deliver (input constraints).
    velocity_filter : float
        Weight alpha of the new sample in the rate low-pass. Default 0.5: with the
        model-predicted rate the filter does not need to be slower to reject the encoder quantisation.
    velocity_prediction : float
        Weight (0..1) of the model's acceleration (drive torque from the measured pressures,
        observer's tau_U) used to predict the rate inside the low-pass (:mod:`pam_axis.control.estimator`); 0:
        plain low-pass.
    jacobian : str
        ``"exact"`` (analytic A_i, B_i) or ``"fd"`` (finite differences, the paper's numerical
        variant).
    method : str
        ``"paper"`` (the end-point Newton step, eq. 12-19) or ``"rti"`` (Gauss-Newton real-time iteration on
        the stage cost over the horizon, :mod:`pam_axis.control.rti`).
    rti_state_weights : tuple[float, float, float, float]
        W_x of the RTI stage cost (1/rad, s/rad, 1/Pa, 1/Pa): each error divided by its acceptable size.
    rti_input_weight, rti_rate_weight : float
        w_u (u - u_d) and w_r (u_i - u_{i-1}) weights in units of ``input_scale``.
    rti_qp_tol : float
        Interior-point tolerance of the RTI's QP.
    rti_qp_max_iter : int
        Interior-point iterations per sample at most.
    observer_phi_gain : bool
        The paper's h = [h_1, h_1] instead of [0, h_1].
    mass_estimation : bool
        Estimate the carriage mass online (:mod:`pam_axis.control.mass_estimator`) and use it in the control
        model, the flatness inverse and the observer.
    mass_forgetting, mass_excitation : float
        Forgetting factor per excited sample; excitation below which the estimate is frozen, m^2 rad/s^2.
    mass_bounds : tuple[float, float]
        (lo, hi) of the mass estimate, kg.
    """

    sample_time: float = setting(
        0.002,
        "float",
        Bounds(0.0, lo_open=True, unit="s"),
        key="sample_time_s",
        key_range=(5e-4, 1e-2),
        doc="t_s; also the twin's control period, a whole number of plant time steps",
    )
    horizon: int = setting(75, "int", Bounds(2), key="horizon_steps", key_range=(2, 500), sweep=3, doc="M")
    iterations: int = setting(
        1, "int", Bounds(1), key="iterations", key_range=(1, 10), doc="Newton steps per sample"
    )
    observer: bool = setting(True, "bool", key="observer", sweep=1, doc="disturbance observer on/off")
    observer_gain: float = setting(
        -800.0,
        "float",
        Bounds(hi=0.0, hi_open=True, unit="N m s"),
        key="observer_gain_n_m_s",
        key_range=(-1000.0, -300.0),
        sweep=2,
        doc="h_1 (docs/parameters.md)",
    )
    max_halvings: int = setting(6, "int", Bounds(0))
    armijo_sigma: float = setting(1e-4, "float", Bounds(0.0, 0.5, lo_open=True, hi_open=True))
    cond_max: float = setting(1e12, "float", Bounds(1.0, lo_open=True))
    input_scale: float = setting(1000.0, "float", Bounds(0.0, lo_open=True, unit="Pa m^3/s"))
    error_scales: tuple[float, float, float, float] = setting(
        (1e-3, 1e-2, 1e4, 1e4), "floats", Bounds(0.0, lo_open=True), length=4
    )
    project_inputs: bool = setting(True, "bool")
    velocity_filter: float = setting(0.5, "float", Bounds(0.0, 1.0, lo_open=True))
    velocity_prediction: float = setting(1.0, "float", Bounds(0.0, 1.0))
    jacobian: str = setting("exact", "str", Bounds(choices=("exact", "fd")))
    method: str = setting(
        "paper",
        "str",
        Bounds(choices=METHODS),
        key="method",
        sweep=4,
        doc="paper (end-point Newton step) or rti (stage-cost real-time iteration)",
    )
    rti_state_weights: tuple[float, float, float, float] = setting(
        (5.0e4, 3.0e2, 5.0e-4, 5.0e-4), "floats", Bounds(0.0, lo_open=True), length=4
    )
    rti_input_weight: float = setting(0.1, "float", Bounds(0.0, lo_open=True))
    rti_rate_weight: float = setting(31.6, "float", Bounds(0.0))
    rti_qp_tol: float = setting(1e-8, "float", Bounds(0.0, 1.0, lo_open=True, hi_open=True))
    rti_qp_max_iter: int = setting(30, "int", Bounds(1))
    observer_phi_gain: bool = setting(False, "bool")
    mass_estimation: bool = setting(
        False,
        "bool",
        key="mass_estimation",
        sweep=5,
        doc="online carriage-mass estimate fed to the control model",
    )
    mass_forgetting: float = setting(0.995, "float", Bounds(0.0, 1.0, lo_open=True))
    mass_excitation: float = setting(0.05, "float", Bounds(0.0, lo_open=True))
    mass_bounds: tuple[float, float] = setting(
        (5.0, 150.0), "floats", Bounds(0.0, lo_open=True, unit="kg"), length=2
    )

    def __post_init__(self) -> None:
        check_fields(self, "ControllerConfig.", CONFIG_STYLE)
        if not self.mass_bounds[0] < self.mass_bounds[1]:
            raise InputError(
                f"ControllerConfig.mass_bounds = {self.mass_bounds!r} must be (lo, hi) with lo < hi kg"
            )

    @classmethod
    def paper_literal(cls, **changes: Any) -> ControllerConfig:
        """Return the paper's exact choices where the defaults deviate.

        The plain low-pass rate estimate (0.3 of the new sample, no model prediction), h = [h_1, h_1] and the
        unweighted SI end error (the QR/SVD solve then handles the badly conditioned S).

        Parameters
        ----------
        **changes : Any
            Further settings, by name, applied on top.
        """
        base: dict[str, Any] = {
            "velocity_filter": 0.3,
            "velocity_prediction": 0.0,
            "observer_phi_gain": True,
            "error_scales": (1.0, 1.0, 1.0, 1.0),
        }
        base.update(changes)
        return cls(**base)

    @property
    def prediction_horizon(self) -> float:
        """T_P = M t_s, s."""
        return self.horizon * self.sample_time

    @classmethod
    def from_file_keys(cls, values: Mapping[str, Any], **overrides: Any) -> ControllerConfig:
        """Build the settings from ``{file key: value}`` (a scenario's ``[controller]`` table).

        ``overrides`` (by setting name) are applied after the file keys.

        Parameters
        ----------
        values : Mapping[str, Any]
            Setting values by their file key.
        **overrides : Any
            Setting values by setting name.
        """
        by_key = {k.key: k.name for k in file_keys()}
        settings = {by_key[k]: v for k, v in values.items()}
        return cls(**{**settings, **overrides})


@dataclass(frozen=True)
class FileKey:
    """A controller setting as a scenario file key.

    Attributes
    ----------
    key : str
        The key in the ``[controller]`` table.
    name : str
        The :class:`ControllerConfig` field.
    kind : str
        ``"float"``, ``"int"`` or ``"bool"``.
    default : Any
        The default value.
    bounds : Bounds
        The range a file may ask for, with the unit.
    sweep : int
        Position among the controller variations of a sweep (0: not one).
    doc : str
        What the key means.
    """

    key: str
    name: str
    kind: str
    default: Any
    bounds: Bounds
    sweep: int
    doc: str


def file_keys() -> Iterator[FileKey]:
    """Return the settings a scenario file may set, in the order of :class:`ControllerConfig`."""
    for f in dataclasses.fields(ControllerConfig):
        spec = field_spec(f)
        if spec is None or not spec.key:
            continue
        yield FileKey(spec.key, f.name, spec.kind, f.default, spec.file_bounds, spec.sweep, spec.doc)
