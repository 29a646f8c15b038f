"""The thesis's figures (chapters 4, 5, 6 and 8), drawn from the live model as PNG files.

`figure_plans` lists the figures for one robot and gait; each plan draws itself on a
matplotlib `Figure` (the Agg canvas, no pyplot and no global state) and carries the thesis
caption it stands in for. `render_png` stores that caption in the PNG's metadata ("Title",
"Description"); `write_figures` writes a directory and `figures_zip` an archive.

Joints and links are numbered as in Table 4-1 and Table 5-1, left foot on the ground:
joint 1 left ankle, 2 left knee, 3 left hip, 4 right hip, 5 right knee, 6 right ankle,
T1 the waist; link i is the body joint i drives (1 left shank, 2 left thigh, 3 pelvis,
4 right thigh, 5 right shank, 6 right foot), the trunk is driven by T1. Joint angles,
rates and torques are plotted in the thesis's sign convention
(`robot_description.thesis_from_joint_positions(q, "left")`); positions and motions of
bodies in the solver's world frame (x forward, y left, z up).
"""

from __future__ import annotations

import dataclasses
import io
import math
import zipfile
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from robot_description import JOINT_NAMES, RobotParameters, thesis_from_joint_positions
from server import joint_loop
from server.dynamics import floating_base_state
from server.gait_spec import GaitSpec
from server.solver import GaitSolution, robot_model, solve_gait

__all__ = [
    "DEFAULT_DPI",
    "DEFAULT_RATE_HZ",
    "FigurePlan",
    "Progress",
    "figure_plans",
    "figures_zip",
    "render_png",
    "thesis_joint_order",
    "write_figures",
]

DEFAULT_RATE_HZ = 100.0
DEFAULT_DPI = 100
_SIZE_IN = (8.0, 7.0)
_AXES = ("x", "y", "z")

Progress = Callable[[int, int, str], None]
"""Called after each figure with (figures done, figures in all, file name)."""

# Table 4-1's numbering and the bodies of Table 5-1, left foot on the ground.
_JOINT_LABELS = ("1", "2", "3", "4", "5", "6", "T1")
_LINKS = (
    ("link1", "Link 1", "left shank", "left_knee"),
    ("link2", "Link 2", "left thigh", "left_hip"),
    ("link3", "Link 3", "pelvis", "root_joint"),
    ("link4", "Link 4", "right thigh", "right_hip"),
    ("link5", "Link 5", "right shank", "right_knee"),
    ("link6", "Link 6", "right foot", "right_ankle"),
    ("trunk", "Trunk", "trunk", "waist"),
)
# Figures 6-10 to 6-15 name a setpoint speed and a load, not a row of Table 6-3.
_SINE_CAPTIONS = (
    (2.30, 2613.0),
    (2.30, 46.0),
    (4.59, 46.0),
    (3.06, 46.0),
    (1.53, 46.0),
    (1.53, 2613.0),
)
_SAMPLING_METHODS = (("floor", "(6.1.1)"), ("ceil", "(6.1.2)"), ("round", "(6.1.3)"))


@dataclass(frozen=True)
class FigurePlan:
    """One figure to draw: its file name, the thesis caption it stands in for, and how.

    Attributes:
        name: File stem, e.g. "fig_4-05_joint1_left_ankle".
        title: The thesis's figure number and caption.
        description: What the counterpart shows and how it differs from the thesis's.
        draw: Draws the figure's axes on an empty `Figure`; returns extra text for the
            description (numbers found while drawing), or "".
    """

    name: str
    title: str
    description: str
    draw: Callable[[Figure], str]


def thesis_joint_order() -> tuple[tuple[str, ...], np.ndarray]:
    """Joint names in Table 4-1's order (left foot on the ground) and their signs.

    Returns:
        names: The URDF joint behind θ1..θ6, θT1.
        matrix: (7, 7) signed permutation with θ = matrix @ q.
    """
    matrix = thesis_from_joint_positions(np.eye(len(JOINT_NAMES)), "left")
    names = tuple(JOINT_NAMES[int(np.argmax(np.abs(row)))] for row in matrix)
    return names, matrix


def _bind(function: Callable[..., str], *args: object) -> Callable[[Figure], str]:
    """`function(figure, *args)` as a one-argument draw callback."""
    return lambda figure: function(figure, *args)


def _double_support_spans(t: np.ndarray, support: np.ndarray) -> list[tuple[float, float]]:
    both = np.asarray(support) == "both"
    edges = np.flatnonzero(np.diff(both.astype(int)))
    starts = [0, *(edges + 1)]
    ends = [*edges, len(t) - 1]
    return [(float(t[s]), float(t[e])) for s, e in zip(starts, ends, strict=True) if both[s]]


def _shade(ax: Axes, spans: Sequence[tuple[float, float]]) -> None:
    for start, end in spans:
        ax.axvspan(start, end, color="0.9", lw=0)


def _time_axes(
    figure: Figure,
    rows: int,
    t: np.ndarray,
    spans: Sequence[tuple[float, float]],
    ylabels: Sequence[str],
) -> list[Axes]:
    axes = list(figure.subplots(rows, 1, sharex=True, squeeze=False)[:, 0])
    for ax, label in zip(axes, ylabels, strict=True):
        _shade(ax, spans)
        ax.set_ylabel(label)
        ax.grid(True, lw=0.3)
    axes[-1].set_xlabel("t [s]" + ("  (grey: DFS, white: SFS)" if spans else ""))
    axes[-1].set_xlim(float(t[0]), float(t[-1]))
    return axes


def _xyz(ax: Axes, t: np.ndarray, values: np.ndarray, symbol: str) -> None:
    for column, axis in enumerate(_AXES):
        ax.plot(t, values[:, column], lw=1.0, label=f"{symbol}{axis}")
    ax.legend(loc="upper right", fontsize="small", ncol=3)


def _peak(values: np.ndarray) -> float:
    return float(np.max(np.abs(values))) if len(values) else 0.0


def render_png(plan: FigurePlan, dpi: int = DEFAULT_DPI) -> bytes:
    """The plan drawn as PNG, its caption in the "Title" and "Description" metadata."""
    figure = Figure(figsize=_SIZE_IN, layout="constrained")
    found = plan.draw(figure)
    description = f"{plan.description} {found}".strip()
    figure.suptitle(plan.title, fontsize="medium", fontweight="bold")
    buffer = io.BytesIO()
    figure.savefig(
        buffer,
        format="png",
        dpi=dpi,
        metadata={"Title": plan.title, "Description": description},
    )
    return buffer.getvalue()


def figure_plans(
    params: RobotParameters,
    gait: GaitSpec,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    loop_duration_s: float | None = None,
) -> list[FigurePlan]:
    """Every figure of chapters 4, 5, 6 and 8 that has a counterpart in the live model.

    The walk is solved here; the joint-loop simulations run when their figures are drawn.

    Args:
        rate_hz: Sample rate of the solved walk in [Hz].
        loop_duration_s: Simulate the sinusoidal runs and the march over at most this long,
            in [s]; default the thesis's (experiments.toml's sine duration, the whole walk).
    """
    solution = solve_gait(params, gait, rate_hz)
    plans = _walk_plans(params, solution)
    plans += _sampling_plans()
    plans += _sine_plans(params, loop_duration_s)
    plans += _march_plans(params, solution, loop_duration_s)
    return plans


def _walk_plans(params: RobotParameters, solution: GaitSolution) -> list[FigurePlan]:
    w = solution.walk
    t = np.asarray(w.t)
    spans = _double_support_spans(t, solution.support)
    names, to_thesis = thesis_joint_order()
    theta, theta_d, theta_dd = (np.asarray(x) @ to_thesis.T for x in (w.q, w.qd, w.qdd))
    torque = np.asarray(solution.torque) @ to_thesis.T
    power = np.asarray(solution.power) @ np.abs(to_thesis).T
    plans = []
    for k, (label, joint) in enumerate(zip(_JOINT_LABELS, names, strict=True)):
        tag = f"joint{label}_{joint}"

        def draw_angles(figure: Figure, k: int = k, label: str = label) -> str:
            axes = _time_axes(figure, 3, t, spans, ("θ [rad]", "dθ/dt [rad/s]", "d²θ/dt² [rad/s²]"))
            for ax, values in zip(axes, (theta, theta_d, theta_dd), strict=True):
                ax.plot(t, values[:, k], lw=1.2, color="C0", label=f"θ{label}")
            return (
                f"Peak |dθ{label}/dt| {_peak(theta_d[:, k]):.3f} rad/s, "
                f"peak |d²θ{label}/dt²| {_peak(theta_dd[:, k]):.3f} rad/s²."
            )

        number = 5 + k
        caption = f"Joint {label}" if label != "T1" else "Trunk Joint"
        plans.append(
            FigurePlan(
                f"fig_4-{number:02d}_{tag}",
                f"Figure 4-{number} Angle, Velocity and Acceleration for {caption}",
                f"θ{label} ({joint}) of the solved walk, Table 4-1's sign convention "
                f"(left foot on the ground), over time.",
                draw_angles,
            )
        )

    def draw_torque(figure: Figure, k: int, label: str) -> str:
        axes = _time_axes(figure, 2, t, spans, ("τ [N·m]", "P = ωτ [W]"))
        axes[0].plot(t, torque[:, k], lw=1.2, color="C3")
        axes[1].plot(t, power[:, k], lw=1.2, color="C2")
        return (
            f"Peak |τ{label}| {_peak(torque[:, k]):.2f} N·m, "
            f"peak |P{label}| {_peak(power[:, k]):.3f} W."
        )

    rm = robot_model(params)
    origin, velocity, acceleration, _, _, _, _ = floating_base_state(w)
    motion = rm.tree.motion(
        (w.pelvis_pitch, w.pelvis_pitch_dot, w.pelvis_pitch_ddot),
        origin,
        velocity,
        acceleration,
        w.q,
        w.qd,
        w.qdd,
        everything=True,
    )
    link_figure = 2
    for link_tag, link, body, pin_joint in _LINKS:
        tag = link_tag if link_tag == "trunk" else f"{link_tag}_{body.replace(' ', '_')}"
        j = rm.pin_model.getJointId(pin_joint)
        com, com_v, com_a = motion.com[j], motion.com_velocity[j], motion.com_acceleration[j]
        omega, omega_dot = motion.omega[j], motion.omega_dot[j]
        of_link = f"of CoM of {link} in Reference Frame"
        where = f"{link} is the {body}; world frame of the solver (x forward, y left, z up)."

        def draw_position(figure: Figure, com: np.ndarray = com) -> str:
            axes = _time_axes(figure, 3, t, spans, ("x [m]", "y [m]", "z [m]"))
            for column, ax in enumerate(axes):
                ax.plot(t, com[:, column], lw=1.2, color=f"C{column}")
            span = np.ptp(com, axis=0)
            return f"Ranges x {span[0]:.3f} m, y {span[1]:.3f} m, z {span[2]:.3f} m."

        def draw_pair(
            figure: Figure, first: np.ndarray, second: np.ndarray, symbols: tuple[str, ...]
        ) -> str:
            axes = _time_axes(figure, 2, t, spans, symbols[:2])
            _xyz(axes[0], t, first, symbols[2])
            _xyz(axes[1], t, second, symbols[3])
            return ""

        linear = ("v [m/s]", "a [m/s²]", "v", "a")
        angular = ("ω [rad/s]", "dω/dt [rad/s²]", "ω", "dω/dt ")
        plans += [
            FigurePlan(
                f"fig_5-{link_figure:02d}_{tag}_com_position",
                f"Figure 5-{link_figure} Trajectory {of_link}",
                f"Position of the {body}'s centre of mass. {where}",
                draw_position,
            ),
            FigurePlan(
                f"fig_5-{link_figure + 1:02d}_{tag}_com_linear",
                f"Figure 5-{link_figure + 1} Linear Velocity and Acceleration {of_link}",
                f"Velocity and acceleration of the {body}'s centre of mass. {where}",
                _bind(draw_pair, com_v, com_a, linear),
            ),
            FigurePlan(
                f"fig_5-{link_figure + 2:02d}_{tag}_com_angular",
                f"Figure 5-{link_figure + 2} Angular Velocity and Acceleration {of_link}",
                f"Angular velocity and acceleration of the {body}. {where}",
                _bind(draw_pair, omega, omega_dot, angular),
            ),
        ]
        link_figure += 3
    for k, (label, joint) in enumerate(zip(_JOINT_LABELS, names, strict=True)):
        number = 23 + k
        link = _LINKS[k][1]
        plans.append(
            FigurePlan(
                f"fig_5-{number}_joint{label}_{joint}_torque_power",
                f"Figure 5-{number} Torque and Power for Joint of {link}",
                f"Torque of joint {label} ({joint}, Table 4-1's sign) from inverse dynamics "
                "with the ground wrench split between the feet in DFS (the thesis left DFS "
                "out), and its power P = ωτ, equation (5.3.1).",
                _bind(draw_torque, k, label),
            )
        )
    plans.append(
        FigurePlan(
            "fig_5-30_zmp_com",
            "Figure 5-30 Zero Moment Point in Walking",
            "ZMP (equation 3.4.1, and simplified as equation 5.4.1) and the CoM's ground "
            "projection (5.4.3)-(5.4.4), world frame; dash-dot: the support polygons (the "
            "stable region) of the walk's phases.",
            _bind(_draw_zmp, solution),
        )
    )
    return plans


def _distinct_polygons(polygons: Sequence[np.ndarray]) -> list[np.ndarray]:
    seen: dict[bytes, np.ndarray] = {}
    for polygon in polygons:
        key = np.round(np.asarray(polygon), 4).tobytes()
        seen.setdefault(key, np.asarray(polygon))
    return list(seen.values())


def _draw_zmp(figure: Figure, solution: GaitSolution, t_end_s: float | None = None) -> str:
    t = np.asarray(solution.walk.t)
    keep = slice(None) if t_end_s is None else t <= t_end_s
    mosaic = figure.subplot_mosaic([["plan"], ["x"], ["y"]], height_ratios=[2, 1, 1])
    plan_ax, x_ax, y_ax = mosaic["plan"], mosaic["x"], mosaic["y"]
    for polygon in _distinct_polygons(solution.support_polygon):
        closed = np.vstack([polygon, polygon[:1]])
        plan_ax.plot(closed[:, 0], closed[:, 1], "k-.", lw=0.7)
    zmp, simple, com = (
        np.asarray(a)[keep] for a in (solution.zmp, solution.zmp_simplified, solution.com)
    )
    plan_ax.plot(zmp[:, 0], zmp[:, 1], lw=1.2, color="C3", label="ZMP (3.4.1)")
    plan_ax.plot(simple[:, 0], simple[:, 1], lw=0.9, ls="--", color="C1", label="ZMP (5.4.1)")
    plan_ax.plot(com[:, 0], com[:, 1], lw=1.2, color="C0", label="CoM (5.4.3)-(5.4.4)")
    plan_ax.set_xlabel("x [m]")
    plan_ax.set_ylabel("y [m]")
    plan_ax.set_aspect("equal", adjustable="datalim")
    plan_ax.legend(loc="upper right", fontsize="small")
    plan_ax.grid(True, lw=0.3)
    spans = _double_support_spans(t[keep], np.asarray(solution.support)[keep])
    for ax, column, axis in ((x_ax, 0, "x"), (y_ax, 1, "y")):
        _shade(ax, spans)
        ax.plot(t[keep], zmp[:, column], lw=1.2, color="C3")
        ax.plot(t[keep], com[:, column], lw=1.2, color="C0")
        ax.set_ylabel(f"{axis} [m]")
        ax.grid(True, lw=0.3)
    y_ax.set_xlabel("t [s]  (grey: DFS)")
    margin = np.asarray(solution.margin)[keep]
    inside = float(np.mean(margin >= 0.0))
    gap = float(np.max(np.linalg.norm(zmp - com[:, :2], axis=1)))
    return (
        f"ZMP inside the support polygon {inside:.1%} of the time, smallest margin "
        f"{float(np.min(margin)) * 1e3:.1f} mm; largest |ZMP − CoM| {gap * 1e3:.1f} mm."
    )


def _sampling_plans() -> list[FigurePlan]:
    study = joint_loop.load_experiments().sampling_study
    frequency_hz = study.frequencies_hz[0]
    period_s = 1.0 / (10.0 * frequency_hz)
    t = np.linspace(0.0, 1.0 / frequency_hz, 2001)

    def original(times: np.ndarray) -> np.ndarray:
        return study.amplitude * np.sin(2.0 * math.pi * frequency_hz * times)

    def draw_method(figure: Figure, method: joint_loop.SetpointMethod) -> str:
        sampled_at = joint_loop.setpoint_sample_times(t, period_s, method)
        top, bottom = figure.subplots(2, 1, sharex=True)
        top.plot(t, original(t), lw=1.2, label="f(t)")
        top.plot(t, original(sampled_at), lw=1.2, drawstyle="steps-post", label="F(t)")
        top.set_ylabel("f, F [rad]")
        top.legend(loc="upper right", fontsize="small")
        bottom.plot(t, original(sampled_at) - original(t), lw=1.0, color="C3")
        bottom.set_ylabel("F − f [rad]")
        bottom.set_xlabel("t [s]")
        for ax in (top, bottom):
            ax.grid(True, lw=0.3)
        shift = float(np.mean(t - sampled_at))
        error = float(np.sqrt(np.mean((original(sampled_at) - original(t)) ** 2)))
        return (
            f"Mean shift t − t_sample = {shift / period_s:+.3f} Ts "
            f"({shift * 1e3:+.1f} ms); RMS error {error:.3f} rad."
        )

    plans = []
    for number, (method, equation) in enumerate(_SAMPLING_METHODS, start=1):
        plans.append(
            FigurePlan(
                f"fig_6-0{number}_sampling_{method}",
                f"Figure 6-{number} Setpoint Sampling Method {number}",
                f"f(t) = {study.amplitude:g}·sin(2π·{frequency_hz:g}·t) sampled every "
                f"Ts = {period_s * 1e3:g} ms by {method}, equation {equation}.",
                _bind(draw_method, method),
            )
        )

    rate_multiple = study.thesis_rate_multiple
    step_s = 1e-4
    tracking_t = np.arange(0.0, 2.0 / frequency_hz + step_s / 2, step_s)

    def tracking() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        import scipy.signal

        a, b, c = study.closed_loop()
        system = scipy.signal.StateSpace(a, b[:, None], c[None, :], np.zeros((1, 1)))
        reference = original(tracking_t)
        held = original(
            joint_loop.setpoint_sample_times(tracking_t, 1.0 / (rate_multiple * frequency_hz))
        )
        _, continuous, _ = scipy.signal.lsim(system, reference, tracking_t, interp=False)
        _, sampled, _ = scipy.signal.lsim(system, held, tracking_t, interp=False)
        return reference, held, np.asarray(continuous), np.asarray(sampled)

    def draw_tracking(figure: Figure, zoom: bool) -> str:
        reference, held, continuous, sampled = tracking()
        ax = figure.subplots()
        window = slice(None)
        if zoom:
            middle = len(tracking_t) // 4
            width = round(2.0 / (rate_multiple * frequency_hz) / step_s)
            window = slice(middle - width, middle + width)
        times = tracking_t[window]
        ax.plot(times, reference[window], lw=1.0, label="setpoint f(t)")
        ax.plot(times, held[window], lw=1.0, drawstyle="steps-post", label="sampled F(t), round")
        ax.plot(times, continuous[window], lw=1.2, ls="--", label="θ tracking f")
        ax.plot(times, sampled[window], lw=1.2, label="θ tracking F")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("angle [rad]")
        ax.grid(True, lw=0.3)
        ax.legend(loc="best", fontsize="small")
        settled = tracking_t >= 1.0 / frequency_hz
        gap = float(np.max(np.abs(sampled - continuous)[settled]))
        return f"Largest |θ_F − θ_f| after one period {gap / study.amplitude:.2%} of the amplitude."

    common = (
        f"Section 6.2's continuous motor position loop (Kp = {study.kp_v_rad:g} V/rad) "
        f"tracking f(t) = {study.amplitude:g}·sin(2π·{frequency_hz:g}·t) directly and through "
        f"setpoints sampled at {rate_multiple:g} times the signal frequency (round, 6.1.3)."
    )
    plans.append(
        FigurePlan(
            "fig_6-04_setpoint_tracking",
            "Figure 6-4 Setpoint Tracking",
            common,
            _bind(draw_tracking, False),
        )
    )
    plans.append(
        FigurePlan(
            "fig_6-05_setpoint_tracking_detail",
            "Figure 6-5 Setpoint Tracking (detailed)",
            common + " Zoomed on two setpoint periods.",
            _bind(draw_tracking, True),
        )
    )
    return plans


def _draw_loop(figure: Figure, result: joint_loop.JointLoopResult, sign: float = 1.0) -> None:
    angle_ax, duty_ax, error_ax = figure.subplots(3, 1, sharex=True)
    angle_ax.plot(result.t_s, sign * result.reference_deg, lw=1.0, label="trajectory")
    angle_ax.plot(result.t_s, sign * result.response_deg, lw=1.0, label="response")
    angle_ax.set_ylabel("angle [deg]")
    angle_ax.legend(loc="upper right", fontsize="small")
    duty_ax.plot(result.t_s, sign * result.duty * 100.0, lw=0.6, color="C2")
    duty_ax.set_ylabel("PWM duty [%]")
    error_ax.plot(result.t_s, sign * result.error_deg, lw=0.6, color="C3")
    error_ax.set_ylabel("error [deg]")
    error_ax.set_xlabel("t [s]")
    for ax in (angle_ax, duty_ax, error_ax):
        ax.grid(True, lw=0.3)


def _sine_plans(params: RobotParameters, loop_duration_s: float | None) -> list[FigurePlan]:
    experiments = joint_loop.load_experiments()
    if loop_duration_s is not None:
        experiments = dataclasses.replace(
            experiments, sine_duration_s=min(loop_duration_s, experiments.sine_duration_s)
        )

    def draw(figure: Figure, run: joint_loop.TrackingRun) -> str:
        result = joint_loop.simulate_tracking_run(params, run, experiments)
        _draw_loop(figure, result)
        m = result.metrics
        return (
            f"Errors after shifting by the delay: RMS {m.rms_deg:.3f}° (thesis {run.rms_deg:.3f}°), "
            f"ABS {m.abs_deg:.3f}° (thesis {run.abs_deg:.3f}°), delay {m.delay_s:.2f} s "
            f"(thesis {run.delay_s:.2f} s); PWM saturated {result.saturated_fraction:.0%} of ticks."
        )

    plans = []
    for number, (speed, load) in enumerate(_SINE_CAPTIONS, start=1):
        rows = [
            run
            for run in experiments.tracking_runs
            if math.isclose(run.max_speed_rad_s, speed) and run.load_g == load
        ]
        run = min(rows, key=lambda row: row.rms_deg)
        plans.append(
            FigurePlan(
                f"fig_6-{9 + number}_sine_run{run.no:02d}",
                f"Figure 6-{9 + number} Sinusoidal Tracking Control Result {number} "
                f"(Max Speed {speed:g} rad/s, Load {load:g}g)",
                f"Simulated single-joint loop, Table 6-3 row {run.no} (the row with this speed "
                f"and load and the smallest RMS error; the caption names no row): "
                f"{run.amplitude_deg:g}°·sin(2πt/{run.period_s:g} s), P {run.p:g}, "
                f"D {run.d:g}, {experiments.sine_duration_s:g} s.",
                _bind(draw, run),
            )
        )
    return plans


def _march_plans(
    params: RobotParameters, solution: GaitSolution, loop_duration_s: float | None
) -> list[FigurePlan]:
    t = np.asarray(solution.walk.t)
    keep = t <= (t[-1] if loop_duration_s is None else loop_duration_s)
    names, to_thesis = thesis_joint_order()
    signs = to_thesis.sum(axis=1)
    cache: dict[str, joint_loop.JointLoopResult] = {}

    def results() -> dict[str, joint_loop.JointLoopResult]:
        if not cache:
            cache.update(
                joint_loop.simulate_march(
                    params,
                    t[keep],
                    np.asarray(solution.walk.q)[keep],
                    np.asarray(solution.torque)[keep],
                    JOINT_NAMES,
                )
            )
        return cache

    def draw(figure: Figure, joint: str, sign: float) -> str:
        result = results()[joint]
        _draw_loop(figure, result, sign)
        m = result.metrics
        row = joint_loop.load_experiments().march_result(joint)
        return (
            f"Max error {m.max_deg:.2f}° (thesis {row.max_deg:.2f}°), RMS {m.rms_deg:.3f}° "
            f"(thesis {row.rms_deg:.3f}°), delay {m.delay_s:.2f} s (thesis {row.delay_s:.2f} s); "
            f"PWM saturated {result.saturated_fraction:.1%} of ticks."
        )

    plans = []
    for k, (label, joint) in enumerate(zip(_JOINT_LABELS, names, strict=True)):
        caption = f"Joint {label}" if label != "T1" else "Trunk Joint"
        plans.append(
            FigurePlan(
                f"fig_8-0{k + 1}_joint{label}_{joint}_march",
                f"Figure 8-{k + 1} Experiment Result for {caption}",
                f"Simulated joint loop of joint {label} ({joint}, Table 4-1's sign) tracking "
                "the solved walk with Table 8-1's gains and the walk's torque as its load: "
                "angle, PWM duty and the controller's error.",
                _bind(draw, joint, float(signs[k])),
            )
        )
    t_end = None if loop_duration_s is None else float(t[keep][-1])
    plans.append(
        FigurePlan(
            "fig_8-08_march_zmp_com",
            "Figure 8-8 Trajectory of ZMP and CoM of the Biped Based on Experiment Result",
            "ZMP and CoM of the planned walk the joint loops track (the simulated tracking "
            "errors are not fed back into the ZMP), world frame, with the support polygons.",
            _bind(_draw_zmp, solution, t_end),
        )
    )
    return plans


def _selected(plans: list[FigurePlan], only: Collection[str] | None) -> list[FigurePlan]:
    if only is None:
        return plans
    return [plan for plan in plans if plan.name in only]


def _rendered(
    params: RobotParameters,
    gait: GaitSpec,
    *,
    rate_hz: float,
    dpi: int,
    loop_duration_s: float | None,
    only: Collection[str] | None,
    progress: Progress | None,
) -> Iterator[tuple[str, bytes]]:
    plans = _selected(
        figure_plans(params, gait, rate_hz=rate_hz, loop_duration_s=loop_duration_s), only
    )
    for done, plan in enumerate(plans, start=1):
        png = render_png(plan, dpi)
        if progress is not None:
            progress(done, len(plans), f"{plan.name}.png")
        yield f"{plan.name}.png", png


def write_figures(
    params: RobotParameters,
    gait: GaitSpec,
    directory: str | Path,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    dpi: int = DEFAULT_DPI,
    loop_duration_s: float | None = None,
    only: Collection[str] | None = None,
    progress: Progress | None = None,
) -> list[Path]:
    """Render the figures into `directory` (created if missing); returns the files written.

    Args:
        only: File stems to render (e.g. {"fig_4-05_joint1_left_ankle"}); default all.
        progress: Called after each figure.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, png in _rendered(
        params,
        gait,
        rate_hz=rate_hz,
        dpi=dpi,
        loop_duration_s=loop_duration_s,
        only=only,
        progress=progress,
    ):
        path = directory / name
        path.write_bytes(png)
        written.append(path)
    return written


def figures_zip(
    params: RobotParameters,
    gait: GaitSpec,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    dpi: int = DEFAULT_DPI,
    loop_duration_s: float | None = None,
    only: Collection[str] | None = None,
    progress: Progress | None = None,
) -> bytes:
    """The figures of `write_figures` as a zip archive (PNG files at its root)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, png in _rendered(
            params,
            gait,
            rate_hz=rate_hz,
            dpi=dpi,
            loop_duration_s=loop_duration_s,
            only=only,
            progress=progress,
        ):
            archive.writestr(name, png)
    return buffer.getvalue()
