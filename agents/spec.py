"""What a controller may know of its episode: :class:`ControllerSpec`.

An agent is handed its own vehicle (size, axle distances, input and rate bounds, references),
the road (its width), the control period and the configured sensor model — the things a racing
team knows of its own car and track — and nothing of the opponent's configuration (behaviour,
gains, start). The names are those of :class:`gp_overtake_env.OvertakeConfig`. Agents rebuild
their internals (QP, constraint generator, filter, predictor) only when the spec changes, so a
seeded family whose episodes differ only in the opponent and the start reuses them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from gp_overtake_env.config import OvertakeConfig


@dataclass(frozen=True)
class ControllerSpec:
    """The controller-visible part of an :class:`~gp_overtake_env.OvertakeConfig` (same field names)."""

    dt: float = 0.2
    """Control period [s]."""
    road_width: float = 12.0
    """Road width [m], edges at ``±road_width / 2``."""
    veh_length: float = 5.0
    """Length of both vehicles [m]."""
    veh_width: float = 2.0
    """Width of both vehicles [m]."""
    l_f: float = 2.0
    l_r: float = 2.0
    ev_u_min: tuple[float, float] = (-15.0, -0.2)
    ev_u_max: tuple[float, float] = (10.0, 0.2)
    ev_du_max: tuple[float, float] = (5.0, 0.1)
    ev_v_ref: float = 60.0
    ev_d_ref: float = 0.0
    ev_phi_ref: float = 0.0
    track: str = "straight"
    """The road: ``"straight"`` or a circuit's name / CSV path (a team knows its track)."""
    ev_a_lat_max: float | None = None
    """The car's lateral grip [m/s²] (``None``: no limit, the paper's car)."""
    opponent_count: int = 1
    """How many opponents race (the observation holds ``4 + 4 K`` numbers): a team sees the field."""
    obs_curvature_preview: int = 0
    """Curvatures the env appends to the observation (its ``obs_curvature_preview``); the agents drop
    them (they read the track themselves)."""
    sensor_noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """The sensor model as configured: std of the noise on the measured TV state ``[x, vx, y, vy]``.

    A team knows its sensor only roughly: the MPC agents take this as the *prior* of their own
    online estimate (:class:`agents.smpc.estimation.SensorNoiseEstimator`) unless told to trust
    it (``sensor_noise="config"``)."""

    @classmethod
    def from_config(cls, config: OvertakeConfig) -> ControllerSpec:
        """The spec of an env config."""
        values = {f.name: getattr(config, f.name) for f in fields(cls) if f.name != "sensor_noise_std"}
        for name in ("ev_u_min", "ev_u_max", "ev_du_max"):
            values[name] = (float(values[name][0]), float(values[name][1]))
        noise = tuple(float(v) for v in config.tv_noise_std)
        return cls(**values, sensor_noise_std=(noise[0], noise[1], noise[2], noise[3]))

    @property
    def d_max(self) -> float:
        """Largest admissible ``|d|`` of a vehicle centre: ``road_width / 2 - veh_width / 2``."""
        return self.road_width / 2.0 - self.veh_width / 2.0

    @property
    def on_circuit(self) -> bool:
        """Is the road a circuit?"""
        return self.track != "straight"

    @property
    def tv_noise_std(self) -> np.ndarray:
        """``sensor_noise_std`` as an array."""
        return np.array(self.sensor_noise_std, dtype=float)

    @property
    def noisy(self) -> bool:
        """Does the configured sensor model have noise?"""
        return any(v > 0 for v in self.sensor_noise_std)
