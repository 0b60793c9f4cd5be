"""From a validated config to a finished run: build the objects, simulate, measure, write.

This is the only module that knows about configs *and* the algorithms; the CLI calls it, the
algorithms never see it.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from smc_pin.config import Config, load_config
from smc_pin.control import (
    AdaptiveSmoothSMC,
    EstimateFilter,
    ProjectedIdentifier,
    SlidingModeController,
    SlidingObserver,
    SlotineLi,
    computed_torque,
)
from smc_pin.control.gains import diag_gain, disturbance_map
from smc_pin.dynamics import TwoLinkClosedForm, load_robot
from smc_pin.dynamics.interface import Array, DynamicsModel
from smc_pin.dynamics.robot import RobotModel
from smc_pin.errors import ConfigError, FrameError, RobotLoadError
from smc_pin.output.files import write_atomic, write_text_atomic
from smc_pin.sim.metrics import summarize
from smc_pin.sim.references import (
    ExpressionReference,
    Reference,
    SinusoidReference,
    WaypointReference,
    check_limits,
)
from smc_pin.sim.signals import Signal
from smc_pin.sim.simulation import ClosedLoop, LoopSettings, Plant, SimulationResult


@dataclass
class Setup:
    """Every object of one run, built from a config (no state shared with another run)."""

    config: Config
    robot: RobotModel
    plant: Plant
    controller_model: DynamicsModel
    controller: SlidingModeController | SlotineLi
    observer: SlidingObserver
    identifier: ProjectedIdentifier | None
    feedback: EstimateFilter
    observer_feedback: EstimateFilter
    reference: Reference
    settings: LoopSettings
    resolved: dict[str, Any]
    warnings: list[str] = field(default_factory=list)

    def closed_loop(self) -> ClosedLoop:
        """The run's closed loop (its log preallocated), ready to ``run`` or to step by hand."""
        return ClosedLoop(
            self.plant, self.controller, self.observer, self.identifier,  # type: ignore[arg-type]
            self.feedback, self.observer_feedback, self.reference, self.settings,
        )  # fmt: skip


@dataclass
class RunResult:
    setup: Setup
    sim: SimulationResult
    summary: dict[str, Any]
    out_dir: Path | None = None
    files: list[Path] = field(default_factory=list)


def _resolve_path(value: str, base: Path) -> str:
    p = Path(value).expanduser()
    return str(p if p.is_absolute() else (base / p).resolve())


def _looks_like_path(value: str) -> bool:
    return "/" in value or value.lower().endswith((".urdf", ".xml"))


def _vector(value: Any, n: int, key: str) -> Array:
    try:
        return diag_gain(value, n, key)
    except ValueError as exc:
        raise ConfigError(f"{exc}") from None


def _guard(section: str, fn: Callable[[], Any]) -> Any:
    """Run ``fn``; a ValueError from an algorithm's checks becomes a ConfigError on ``section``."""
    try:
        return fn()
    except ValueError as exc:
        raise ConfigError(f"{section}.{exc}") from None


def build_reference(cfg: Config, robot: RobotModel) -> Reference:
    """The reference of ``cfg`` for ``robot``; checked against the joint limits unless told not."""
    rc, n, names = cfg.reference, robot.nv, robot.joint_names
    joints = f"one per joint of {robot.name}: {', '.join(names)}"
    reference: Reference
    if rc.q is not None:
        if len(rc.q) != n:
            raise ConfigError(f"reference.q: expected {n} signals ({joints}), got {len(rc.q)}")
        reference = ExpressionReference([Signal(s) for s in rc.q])
    elif rc.sinusoid is not None:
        s = rc.sinusoid
        parts = {
            key: _vector(getattr(s, key), n, f"reference.sinusoid.{key}")
            for key in ("offset", "amplitude", "frequency", "phase")
        }
        reference = SinusoidReference(**parts)
    else:
        w = rc.waypoints
        assert w is not None
        bad = [i for i, q in enumerate(w.q) if len(q) != n]
        if bad:
            raise ConfigError(
                f"reference.waypoints.q[{bad[0]}]: expected {n} values ({joints}), "
                f"got {len(w.q[bad[0]])}"
            )
        if len(w.t) != len(w.q):
            raise ConfigError(f"reference.waypoints: {len(w.t)} times for {len(w.q)} waypoints")
        try:
            reference = WaypointReference(w.t, w.q, repeat=w.repeat)
        except ValueError as exc:
            raise ConfigError(f"reference.{exc}") from None
    if rc.check_limits:
        t = np.arange(0.0, cfg.sim.duration + 1e-12, min(cfg.sim.control_dt, 0.01))
        try:
            check_limits(
                reference, t, robot.position_lower, robot.position_upper, robot.velocity_limit,
                names,
            )  # fmt: skip
        except ValueError as exc:
            raise ConfigError(
                f"reference: {exc} (set reference.check_limits: false to allow it)"
            ) from None
    return reference


def controller_psi_bound(cfg: Config, n: int) -> str | None:
    """ψ T must stay well below 1: the sampled PD (ψ², 2ψ) loses stability near ψ T ≈ 0.6."""
    psi = _vector(cfg.controller.psi, n, "controller.psi")
    worst = float(np.max(psi)) * cfg.sim.control_dt
    if worst >= 0.5:
        return (
            f"controller.psi: psi * control_dt = {worst:g} (at most 0.5): a sampled loop at "
            f"{1 / cfg.sim.control_dt:g} Hz cannot hold a {np.max(psi):g} rad/s bandwidth"
        )
    return None


def _check_signals(cfg: Config, plant: Plant, reference: Reference) -> None:
    """Every signal finite over the horizon, and the payload mass never negative."""
    t = np.arange(0.0, cfg.sim.duration + 1e-12, min(cfg.sim.control_dt, 0.01))
    with np.errstate(all="ignore"):
        named = [("plant.payload_mass", plant.payload_mass(t))]
        named += [(f"plant.disturbance[{i}]", s(t)) for i, s in enumerate(plant.disturbance)]
        kinds = ("", " (velocity)", " (acceleration)")
        for order, values in zip(kinds, reference.sample(t), strict=True):
            named.append((f"reference{order}", values))
    for key, values in named:
        values = np.broadcast_to(values, t.shape + np.shape(values)[1:])
        bad = ~np.isfinite(values)
        if bad.any():
            k = np.nonzero(bad.reshape(t.size, -1).any(axis=1))[0][0]
            raise ConfigError(f"{key}: not a finite number at t = {t[k]:.4g} s")
    m = np.broadcast_to(named[0][1], t.shape)
    if np.any(m < 0):
        k = int(np.argmax(m < 0))
        raise ConfigError(f"plant.payload_mass: negative ({m[k]:.4g} kg) at t = {t[k]:.4g} s")


def parameter_bounds(cfg: Config, k: int) -> tuple[list[float], list[float], list[float]]:
    """p̂(0), p_min, p_max of [m_p, d1..dk]: the config's, or 0, [0, −inf...], [inf...]."""
    ic = cfg.identifier
    p0 = ic.p0 if ic.p0 is not None else [0.0] * (1 + k)
    p_min = ic.p_min if ic.p_min is not None else [0.0] + [-math.inf] * k
    p_max = ic.p_max if ic.p_max is not None else [math.inf] * (1 + k)
    return list(p0), list(p_min), list(p_max)


def build_controller(
    cfg: Config, model: DynamicsModel, b_d: Array, q0: Array
) -> SlidingModeController | SlotineLi:
    """The controller of ``controller.type`` (every one has ``step``, ``eta`` and ``s_c``)."""
    cc, n = cfg.controller, model.nv
    common = dict(
        psi=cc.psi, disturbance_input=b_d, disturbance_feedforward=cc.disturbance_feedforward
    )
    if cc.type == "slotine_li":
        p0, p_min, p_max = parameter_bounds(cfg, b_d.shape[1])
        if cc.kd == "auto":
            H = model.mass_matrix(q0, float(p0[0]))
            kd = diag_gain(cc.psi, n, "psi") * np.diag(H)
        else:
            kd = cc.kd
        return SlotineLi(
            model, psi=cc.psi, kd=kd, gamma=cc.adapt_gamma, disturbance_input=b_d,
            p0=p0, p_min=p_min, p_max=p_max,
        )  # fmt: skip
    if cc.type == "adaptive_smc":
        c = AdaptiveSmoothSMC(model, k=cc.k, lambda_c=cc.lambda_, rho_c=cc.rho, **common)
        c.reset(cc.eta0)
        return c
    if cc.type == "computed_torque":
        return computed_torque(model, **common)
    switching = "sign" if cc.type == "sign_smc" else "tanh"
    c = SlidingModeController(model, k=cc.k, switching=switching, adaptive=False, **common)
    c.reset(-np.asarray(cc.gain, dtype=float))
    return c


def build(cfg: Config, base_dir: Path) -> Setup:
    """Load the robot and build plant, controller, observer and identifier from ``cfg``."""
    rc = cfg.robot
    urdf = _resolve_path(rc.urdf, base_dir) if _looks_like_path(rc.urdf) else rc.urdf
    package_dirs = [_resolve_path(p, base_dir) for p in rc.package_dirs]
    try:
        robot = load_robot(
            urdf,
            payload_frame=rc.payload_frame,
            payload_com=rc.payload_com,
            payload_inertia=rc.payload_inertia,
            package_dirs=package_dirs,
            locked_joints=rc.locked_joints,
            friction=rc.friction,
            torque_limit=rc.torque_limit,
        )
    except FrameError as exc:
        key = "robot.locked_joints" if "to lock" in str(exc) else "robot.payload_frame"
        raise ConfigError(f"{key}: {exc}") from None
    except RobotLoadError as exc:
        raise ConfigError(f"robot.urdf: {exc}") from None
    missing = robot.missing_meshes()
    if missing:
        raise ConfigError(
            f"robot.urdf: the URDF of {robot.name!r} names {len(missing)} mesh file(s) that do not "
            f"exist, first {missing[0]!r} (package dirs searched: {robot.package_dirs or 'none'}; "
            "add the folder holding the package to robot.package_dirs)"
        )
    n = robot.nv

    def closed_form(key: str) -> TwoLinkClosedForm:
        if n != 2:
            raise ConfigError(
                f"{key}: paper_closed_form is the two-link arm; {robot.name} has {n} joints"
            )
        return TwoLinkClosedForm()

    plant_model: DynamicsModel = robot
    if cfg.plant.dynamics == "paper_closed_form":
        plant_model = closed_form("plant.dynamics")
    base_model: DynamicsModel = {
        "plant": plant_model,
        "urdf": robot,
        "paper_closed_form": plant_model if cfg.model.dynamics != "paper_closed_form" else None,
    }[cfg.model.dynamics] or closed_form("model.dynamics")
    controller_model = base_model.perturbed(cfg.model.error, seed=cfg.model.seed)

    # -- plant -------------------------------------------------------------------------------
    k = len(cfg.plant.disturbance)
    b_d = _guard("plant", lambda: disturbance_map(cfg.plant.disturbance_input, n, k))
    if 1 + k > n:
        raise ConfigError(
            f"plant.disturbance: {k} channel(s) make n_p = {1 + k} unknowns for {n} equations "
            f"({robot.name} has {n} joints): Φ^T Φ would be singular. Use at most {n - 1}."
        )
    reference = build_reference(cfg, robot)
    q0 = reference.sample(np.zeros(1))[0][0] if cfg.plant.q0 is None else cfg.plant.q0
    q0 = _vector(q0, n, "plant.q0")
    dq0 = _vector(cfg.plant.dq0, n, "plant.dq0")
    plant = Plant(
        model=plant_model,
        payload_mass=Signal(cfg.plant.payload_mass),
        disturbance=[Signal(s) for s in cfg.plant.disturbance],
        disturbance_input=b_d,
        q0=q0,
        dq0=dq0,
        torque_limit=plant_model.torque_limit.copy(),
    )
    _check_signals(cfg, plant, reference)

    # -- observer and controller ---------------------------------------------------------------
    oc = cfg.observer
    observer = _guard(
        "observer",
        lambda: SlidingObserver(
            controller_model,
            gamma1=oc.gamma1,
            gamma2=oc.gamma2,
            k=oc.k,
            lambda1=oc.lambda1,
            lambda2=oc.lambda2,
            rho1=oc.rho1,
            rho2=oc.rho2,
            disturbance_input=b_d,
            use_disturbance=oc.use_disturbance,
            integrator=oc.integrator,
        ),
    )
    # Forward Euler of the observer's linear part is stable only if Γ2 T < Γ1 (its discrete poles
    # have |z|² = 1 − Γ1 T + Γ2 T²); the Θ terms help only while they are large.
    gamma1, gamma2 = observer.gamma
    unstable = gamma2 * cfg.sim.control_dt >= gamma1
    if np.any(unstable):
        j = int(np.argmax(unstable))
        raise ConfigError(
            f"observer.gamma2: gamma2 * control_dt = {gamma2[j] * cfg.sim.control_dt:g} "
            f"is not below gamma1 = {gamma1[j]:g} (joint {robot.joint_names[j]!r}): the "
            "sampled observer is unstable. Raise gamma1, lower gamma2 or shorten sim.control_dt."
        )
    fast = controller_psi_bound(cfg, n)
    if fast is not None:
        raise ConfigError(fast)
    q_hat0 = q0 if oc.q_hat0 is None else oc.q_hat0
    _guard("observer", lambda: observer.reset(q_hat0, oc.dq_hat0, oc.theta1_0, oc.theta2_0))
    controller = _guard("controller", lambda: build_controller(cfg, controller_model, b_d, q0))

    # -- identifier ----------------------------------------------------------------------------
    ic = cfg.identifier
    n_p = 1 + k
    p0, p_min, p_max = parameter_bounds(cfg, k)
    for key, arr in (("p0", p0), ("p_min", p_min), ("p_max", p_max)):
        if len(arr) != n_p:
            raise ConfigError(
                f"identifier.{key}: expected {n_p} values [m_p, d1..d{k}], got {len(arr)}"
            )
    identifier = None
    if ic.enabled:
        identifier = _guard(
            "identifier",
            lambda: ProjectedIdentifier(
                controller_model,
                disturbance_input=b_d,
                p0=p0,
                p_min=p_min,
                p_max=p_max,
                min_rcond=ic.min_rcond,
            ),
        )
    fbc, fbo = ic.feedback.controller, ic.feedback.observer
    warnings: list[str] = []
    if ic.enabled and fbo.mode != "off":
        tau_o = 0.0 if fbo.mode == "raw" else fbo.tau
        weak = tau_o * gamma1 <= 1.0
        if np.any(weak):
            j = int(np.argmax(weak))
            warnings.append(
                f"identifier.feedback.observer: tau * gamma1 = {tau_o * gamma1[j]:g} <= 1 "
                f"on joint {robot.joint_names[j]!r}; the observer fed with its own estimate is a "
                "third-order loop that is stable only for tau > 1/gamma1 (expect chattering)"
            )
    feedback = EstimateFilter(p0, mode=fbc.mode if ic.enabled else "off", tau=fbc.tau)
    observer_feedback = EstimateFilter(p0, mode=fbo.mode if ic.enabled else "off", tau=fbo.tau)

    sc = cfg.sim
    if sc.duration / sc.control_dt > 5e7:
        raise ConfigError(
            f"sim: duration / control_dt = {sc.duration / sc.control_dt:.3g} samples (at most 5e7)"
        )
    settings = LoopSettings(
        duration=sc.duration,
        control_dt=sc.control_dt,
        substeps=sc.substeps,
        state_bound=sc.state_bound,
        pairing=ic.pairing,
        velocity_source=cfg.velocity.source,
        velocity_cutoff_hz=cfg.velocity.cutoff_hz,
        noise_std=_vector(cfg.sensor.noise_std, n, "sensor.noise_std"),
        quantization=_vector(cfg.sensor.quantization, n, "sensor.quantization"),
        delay=cfg.sensor.delay,
        seed=cfg.sensor.seed,
    )
    resolved = cfg.to_dict()
    resolved["robot"]["urdf"] = urdf
    resolved["robot"]["package_dirs"] = package_dirs
    resolved["observer"]["q_hat0"] = np.asarray(q_hat0, dtype=float).tolist()
    resolved["plant"]["q0"] = q0.tolist()
    resolved["identifier"].update(p0=list(p0), p_min=list(p_min), p_max=list(p_max))
    return Setup(
        config=cfg,
        robot=robot,
        plant=plant,
        controller_model=controller_model,
        controller=controller,
        observer=observer,
        identifier=identifier,
        feedback=feedback,
        observer_feedback=observer_feedback,
        reference=reference,
        settings=settings,
        resolved=resolved,
        warnings=warnings,
    )


def run(
    setup: Setup,
    progress: bool = False,
    callbacks: list[Callable[[int, dict[str, Array]], None]] | None = None,
) -> tuple[SimulationResult, dict[str, Any]]:
    """Simulate a built setup and summarise it."""
    bar = None
    callbacks = list(callbacks or [])
    if progress:
        from tqdm import tqdm

        total = int(round(setup.settings.duration / setup.settings.control_dt))
        bar = tqdm(total=total, unit="step", unit_scale=True, desc="simulating", leave=False)
        every = max(1, total // 200)

        def tick(k: int, log: dict[str, Array]) -> None:
            if (k + 1) % every == 0:
                bar.update(every)

        callbacks.append(tick)

    try:
        result = setup.closed_loop().run(callbacks)
    finally:
        if bar is not None:
            bar.close()
    summary = summarize(
        result.log, after=setup.config.metrics.after, torque_limit=setup.plant.torque_limit
    )
    summary.update(
        ill_conditioned_steps=(
            setup.identifier.ill_conditioned_steps if setup.identifier is not None else 0
        ),
        diverged=result.diverged,
        divergence_reason=result.reason if result.diverged else "",
        interrupted=result.interrupted,
        steps=result.steps,
        sim_time_s=result.steps * setup.settings.control_dt,
        loop_wall_time_s=result.loop_wall_time_s,
        joint_names=setup.robot.joint_names,
        warnings=list(setup.warnings),
    )
    return result, summary


def default_out_dir(config_path: Path) -> Path:
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    return Path("runs") / f"{config_path.stem}-{stamp}"


def write_results(
    out_dir: Path,
    setup: Setup,
    result: SimulationResult,
    summary: dict[str, Any],
    figures: tuple[str, ...] = ("tracking", "identification"),
) -> list[Path]:
    """Write config.yaml, summary.json, log.npz and the figures, each whole or not at all."""
    files = [
        write_text_atomic(out_dir / "config.yaml", yaml.safe_dump(setup.resolved, sort_keys=False)),
    ]

    def write_npz(fh: io.BufferedWriter) -> None:
        # uncompressed: deflate shrinks a float log by about 10% at 20x the time (measured on the
        # two-link's 2.6 MB: 0.084 s against 0.004 s), time the figure helpers need the CPU for
        np.savez(fh, **result.log)

    files.append(write_atomic(out_dir / "log.npz", write_npz))
    if result.steps > 1 and figures:
        from smc_pin.output.plots import write_figures  # matplotlib: 0.5 s to import

        title = f"{setup.robot.name}: {out_dir.name}"
        files += write_figures(
            out_dir, result.log, setup.robot.joint_names, setup.plant.torque_limit, title, figures
        )
    files.append(
        write_text_atomic(out_dir / "summary.json", json.dumps(_jsonable(summary), indent=2) + "\n")
    )
    return files


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    return x


def prepare_out_dir(out: str | Path | None, config_path: Path) -> Path:
    """The results folder; an existing non-empty folder is refused (never overwritten)."""
    out_dir = Path(out) if out is not None else default_out_dir(config_path)
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise ConfigError(
            f"results folder {out_dir} already exists and is not empty; choose another --out"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    return out_dir


def format_summary(summary: dict[str, Any]) -> str:
    """A small text table of the per-joint metrics and the scalars."""
    names = summary["joint_names"]
    rows = [
        ("tracking_rms (rad)", "tracking_rms", "{:.3e}"),
        ("tracking_max (rad)", "tracking_max", "{:.3e}"),
        ("velocity_error_rms (rad/s)", "velocity_error_rms", "{:.3e}"),
        ("control_tv_per_s (N·m/s)", "control_tv_per_s", "{:.1f}"),
        ("max_abs_torque (N·m)", "max_abs_torque", "{:.2f}"),
        ("saturation_fraction", "saturation_fraction", "{:.4f}"),
    ]
    width = max(12, *(len(n) for n in names))
    lines = [f"{'metric (t >= ' + str(summary['metrics_after_s']) + ' s)':30s}"
             + "".join(f"{n:>{width + 2}s}" for n in names)]  # fmt: skip
    for label, key, fmt in rows:
        lines.append(
            f"{label:30s}" + "".join(f"{fmt.format(v):>{width + 2}s}" for v in summary[key])
        )
    lines.append(f"{'payload_error_rms (kg)':30s}{summary['payload_error_rms']:.4f}")
    d = ", ".join(f"{v:.4f}" for v in summary["disturbance_error_rms"])
    lines.append(f"{'disturbance_error_rms (N·m)':30s}{d}")
    lines.append(f"{'ill_conditioned_steps':30s}{summary['ill_conditioned_steps']}")
    lines.append(
        f"{'steps':30s}{summary['steps']}  (simulated {summary['sim_time_s']:.3f} s, "
        f"loop {summary['loop_wall_time_s']:.2f} s, total {summary.get('wall_time_s', 0):.2f} s"
        + (
            f", {summary['process_time_s']:.2f} s since smc-pin started)"
            if summary.get("process_time_s")
            else ")"
        )
    )
    for warning in summary.get("warnings", []):
        lines.append(f"WARNING: {warning}")
    if summary["diverged"]:
        lines.append(f"DIVERGED: {summary['divergence_reason']}")
    if summary.get("interrupted"):
        lines.append("INTERRUPTED: results so far were written")
    return "\n".join(lines)


def write_animation(out_dir: Path, setup: Setup, log: dict[str, Array]) -> Path:
    """``animation.html``: the self-contained replay of the run."""
    from smc_pin.viz import write_html

    vc = setup.config.viz
    return write_html(
        setup.robot,
        log,
        out_dir / "animation.html",
        fps=vc.fps,
        title=f"{setup.robot.name}: {out_dir.name}",
        ghost=vc.ghost,
        payload_radius=vc.payload_radius,
    )


def _simulate_live(
    setup: Setup, progress: bool, echo: Callable[[str], None]
) -> tuple[SimulationResult, dict[str, Any]]:
    """The run with a live MeshCat view; the server is closed on every way out."""
    from smc_pin.viz import LiveViewer

    vc = setup.config.viz
    m_ref = float(np.max(setup.plant.payload_mass(np.linspace(0, setup.settings.duration, 200))))
    with LiveViewer(
        setup.robot, ghost=vc.ghost, payload_radius=vc.payload_radius, payload_mass_ref=m_ref
    ) as viewer:
        echo(f"MeshCat viewer (local only): {viewer.url}")
        q0 = setup.plant.q0
        viewer.show(q0, setup.reference.sample(np.zeros(1))[0][0], m_ref, t=0.0)
        if vc.start_delay > 0:
            echo(f"starting in {vc.start_delay:g} s (viz.start_delay)")
            time.sleep(vc.start_delay)
        streamer = viewer.streamer(speed=vc.speed, fps=vc.fps)
        result, summary = run(setup, progress=progress, callbacks=[streamer])
        if vc.hold > 0 and not result.interrupted:
            echo(f"keeping the viewer open for {vc.hold:g} s (viz.hold; Ctrl-C to stop)")
            try:
                time.sleep(vc.hold)
            except KeyboardInterrupt:
                pass
    return result, summary


def run_config_file(
    path: Path,
    out: str | Path | None = None,
    overrides: list[str] | None = None,
    progress: bool = True,
    echo: Callable[[str], None] = print,
    viz: bool | None = None,
    html: bool | None = None,
    started: float | None = None,
) -> RunResult:
    """``smc-pin run``: load, build, simulate (optionally live in MeshCat), write, summarise.

    ``started``: a ``time.perf_counter()`` stamp of the program's start (the CLI passes the
    moment smc_pin was first imported); the summary then gives ``process_time_s`` from it.
    """
    start = time.perf_counter()
    cfg, base = load_config(path, overrides)
    if viz is not None:
        cfg.viz.meshcat = viz
    if html is not None:
        cfg.viz.html = html
    setup = build(cfg, base)
    setup.resolved["viz"] = cfg.viz.model_dump(mode="json")
    out_dir = prepare_out_dir(out, Path(path))
    # Helpers warm up (imports, caches) on the other core while the loop runs, then write the
    # figures and the replay while this process writes the log; each falls back to this process.
    from smc_pin.output.background import BackgroundWriter

    helpers = {"figures": BackgroundWriter("figures", setup.resolved)}
    if cfg.viz.html:
        helpers["replay"] = BackgroundWriter("replay", setup.resolved)
    try:
        if cfg.viz.meshcat:
            result, summary = _simulate_live(setup, progress, echo)
        else:
            result, summary = run(setup, progress=progress)
        summary["wall_time_s"] = time.perf_counter() - start
        files = _write_with_helpers(out_dir, setup, result, summary, helpers, echo)
    finally:
        for helper in helpers.values():
            helper.close()
    summary["wall_time_s"] = time.perf_counter() - start
    if started is not None:
        summary["process_time_s"] = time.perf_counter() - started
    write_text_atomic(out_dir / "summary.json", json.dumps(_jsonable(summary), indent=2) + "\n")
    echo(format_summary(summary))
    echo(f"results: {out_dir}")
    if (out_dir / "animation.html").is_file():
        echo(f"replay:  {out_dir / 'animation.html'} (open in any browser)")
    if result.interrupted:
        raise KeyboardInterrupt
    return RunResult(setup=setup, sim=result, summary=summary, out_dir=out_dir, files=files)


def _write_with_helpers(
    out_dir: Path,
    setup: Setup,
    result: SimulationResult,
    summary: dict[str, Any],
    helpers: dict[str, Any],
    echo: Callable[[str], None],
) -> list[Path]:
    """The result files; each figure and the replay through its helper (a thread waits on
    each), while this process writes the log; what a helper could not do is done here."""
    from threading import Thread

    if result.steps <= 1:
        return write_results(out_dir, setup, result, summary)
    figure_args = {
        "log": result.log, "joint_names": setup.robot.joint_names,
        "torque_limit": setup.plant.torque_limit, "title": f"{setup.robot.name}: {out_dir.name}",
    }  # fmt: skip
    jobs: dict[str, Any] = {"figures": {**figure_args, "which": ("tracking", "identification")}}
    if "replay" in helpers:
        jobs["replay"] = result.log
    problems: dict[str, str] = {}
    threads = [
        Thread(
            target=lambda k=kind: problems.__setitem__(k, helpers[k].write(out_dir, jobs[k])),
            daemon=True,  # never keeps the interpreter alive after Ctrl-C
        )
        for kind in jobs
    ]
    for thread in threads:
        thread.start()
    files = write_results(out_dir, setup, result, summary, figures=())
    for thread in threads:
        thread.join()
    for kind, problem in problems.items():
        if problem:  # do here what the helper could not
            echo(f"note: writing the {kind} in this process ({problem})")
            if kind == "replay":
                write_animation(out_dir, setup, result.log)
            else:
                from smc_pin.output.plots import write_figures  # matplotlib: 0.5 s to import

                write_figures(out_dir, **jobs[kind])
    files += [out_dir / f"{name}.png" for name in jobs["figures"]["which"]]
    if "replay" in jobs:
        files.append(out_dir / "animation.html")
    return files


def view_run(
    run_dir: Path,
    speed: float = 1.0,
    hold: float | None = None,
    echo: Callable[[str], None] = print,
) -> None:
    """``smc-pin view``: replay a saved run in a live viewer."""
    from smc_pin.viz import LiveViewer

    run_dir = Path(run_dir)
    for name in ("config.yaml", "log.npz"):
        if not (run_dir / name).is_file():
            raise ConfigError(f"{run_dir} is not a results folder: {name} is missing")
    if not speed > 0:
        raise ConfigError(f"--speed must be positive, got {speed}")
    cfg, base = load_config(run_dir / "config.yaml")
    setup = build(cfg, base)
    with np.load(run_dir / "log.npz") as data:
        log = {k: data[k] for k in data.files}
    vc = cfg.viz
    m_ref = float(np.max(log["p_true"][:, 0])) if len(log["t"]) else 1.0
    with LiveViewer(
        setup.robot, ghost=vc.ghost, payload_radius=vc.payload_radius, payload_mass_ref=m_ref
    ) as viewer:
        echo(f"MeshCat viewer (local only): {viewer.url}")
        if vc.start_delay > 0 and hold is None:
            time.sleep(vc.start_delay)
        viewer.play(log, speed=speed, fps=vc.fps)
        wait = vc.hold if hold is None else hold
        if wait == float("inf"):
            echo("replay finished; Ctrl-C to close the viewer")
        try:
            time.sleep(wait) if wait != float("inf") else _sleep_forever()
        except KeyboardInterrupt:
            pass


def _sleep_forever() -> None:
    while True:
        time.sleep(3600)
