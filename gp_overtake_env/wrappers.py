"""RL-facing views of ``Overtake-v0``.

:class:`RelativeObservation` replaces the physical observation by a float32,
translation-invariant, roughly unit-scaled one (each feature clipped to ``[-10, 10]``):

| idx | feature                    | formula                   |
|-----|----------------------------|---------------------------|
| 0   | gap to the TV              | ``(x - s) / 50``          |
| 1   | speed relative to the TV   | ``(vx - v) / 10``         |
| 2   | EV speed error             | ``(v - v_ref) / 10``      |
| 3   | EV lateral position        | ``d / d_max``             |
| 4   | TV lateral position        | ``y / d_max``             |
| 5   | lateral offset TV - EV     | ``(y - d) / d_max``       |
| 6   | EV heading                 | ``phi / 0.2``             |
| 7   | TV lateral speed           | ``vy / 2``                |

With ``track_preview=K`` (for circuits; ``K >= 1``) ``3 + K`` features of the road follow, all
computed from the EV's ``s`` on the episode's own track (``config.track``, which a team knows;
the straight road gives the constants of a ``road_width`` road with no corners):

| idx    | feature                        | formula                                        |
|--------|--------------------------------|------------------------------------------------|
| 8      | room to the left edge          | ``(w_left(s) - w/2 - d) / d_max``              |
| 9      | room to the right edge         | ``(w_right(s) - w/2 + d) / d_max``             |
| 10     | speed over the grip profile    | ``(v - v_grip(s)) / 10``                       |
| 11..   | curvature ahead                | ``50 κ(s + 15 j)``, ``j = 1..K``               |

``w`` is the car's width and ``v_grip`` the car's grip-limited speed profile of the lap
(:func:`gp_overtake_env.frenet.grip_speed_profile` with ``ev_a_lat_max``, braking ``-ev_u_min[0]``,
acceleration ``ev_u_max[0]``, capped at ``ev_v_ref``; ``ev_v_ref`` everywhere without a grip
limit). The default (``track_preview=0``) is the 8 features above, unchanged.

**Several opponents** (``opponent_slots=J``, ``1 <= J <= 4``; for traffic, SPEC §10): the 8
features above are replaced by ``3 + 6 J``: the EV's own ``speed_error``, ``d / d_max`` and
``phi / 0.2``, then ``J`` slots of one opponent each:

| idx (slot j)   | feature                    | formula                         |
|----------------|----------------------------|---------------------------------|
| 3 + 6 j        | gap                        | ``(x - s) / 50``                |
| 4 + 6 j        | speed relative to the EV   | ``(vx - v) / 10``               |
| 5 + 6 j        | its lateral position       | ``y / d_max``                   |
| 6 + 6 j        | lateral offset to the EV   | ``(y - d) / d_max``             |
| 7 + 6 j        | its lateral speed          | ``vy / 2``                      |
| 8 + 6 j        | present                    | 1 (0 for an empty slot)         |

The slots hold the ``J`` opponents nearest to the EV along the road (smallest ``|x - s|``), in
road order (the furthest behind first), so a slot keeps its car while the order holds; slots
beyond the race's opponents are empty: ``present = 0``, gap :data:`FEATURE_LIMIT` (far ahead),
the rest 0. The road features (``track_preview``) follow as above. ``opponent_slots=0`` (the
default) is the one-opponent view above, bit for bit, and needs exactly one opponent.

For the action use Gymnasium's own wrapper: ``RescaleAction(env, -1.0, 1.0)``.
:func:`make_rl_env` applies both.
"""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gp_overtake_env.env import OvertakeEnv

FEATURE_NAMES = ("gap", "rel_speed", "speed_error", "d", "y", "lateral_offset", "phi", "vy")
TRACK_FEATURE_NAMES = ("room_left", "room_right", "grip_speed_margin")
"""The road features of ``track_preview > 0``, before the ``K`` curvatures ``kappa_1 .. kappa_K``."""
FEATURE_LIMIT = 10.0
PREVIEW_SPACING = 15.0
"""[m] Between the curvature preview points: ``K = 12`` sees 180 m, a braking zone at 60 m/s."""
KAPPA_SCALE = 50.0
"""[m] The curvature features are ``KAPPA_SCALE κ``: a 50 m radius corner is 1."""
EGO_FEATURE_NAMES = ("speed_error", "d", "phi")
"""The EV's own features of ``opponent_slots > 0``, before the slots."""
OPPONENT_FEATURE_NAMES = ("gap", "rel_speed", "y", "lateral_offset", "vy", "present")
"""One opponent slot's features (``opponent_slots > 0``)."""
MAX_OPPONENT_SLOTS = 4
"""The most opponents a race has (``config["opponents"]``), so the most slots."""


class ObservationScales(Protocol):
    """What :func:`relative_observation` reads of a config (an ``OvertakeConfig`` has both)."""

    @property
    def d_max(self) -> float: ...

    @property
    def ev_v_ref(self) -> float: ...


class TrackScales(ObservationScales, Protocol):
    """What :func:`track_features` reads of a config (an ``OvertakeConfig`` and a
    :class:`~agents.spec.ControllerSpec` have all of it)."""

    @property
    def track(self) -> str: ...

    @property
    def road_width(self) -> float: ...

    @property
    def veh_width(self) -> float: ...

    @property
    def ev_a_lat_max(self) -> float | None: ...

    @property
    def ev_u_min(self) -> Any: ...

    @property
    def ev_u_max(self) -> Any: ...


def relative_observation(obs: np.ndarray, config: ObservationScales) -> np.ndarray:
    """The :class:`RelativeObservation` features of one physical observation (pure function)."""
    if len(obs) != 8:
        raise ValueError(
            f"relative_observation needs the 8-entry one-opponent observation, got {len(obs)} entries"
        )
    s, d, phi, v, x, vx, y, vy = (float(z) for z in obs)
    d_max = config.d_max
    features = np.array(
        (
            (x - s) / 50.0,
            (vx - v) / 10.0,
            (v - config.ev_v_ref) / 10.0,
            d / d_max,
            y / d_max,
            (y - d) / d_max,
            phi / 0.2,
            vy / 2.0,
        ),
        dtype=np.float32,
    )
    return np.clip(features, -FEATURE_LIMIT, FEATURE_LIMIT)


def check_opponent_slots(value: object) -> int:
    """``value`` (an int or numpy integer) as an int in ``0..MAX_OPPONENT_SLOTS``, else a ``ValueError``
    naming ``opponent_slots``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"opponent_slots must be an int in 0..{MAX_OPPONENT_SLOTS}, got {value!r}")
    if not 0 <= value <= MAX_OPPONENT_SLOTS:
        raise ValueError(f"opponent_slots must be an int in 0..{MAX_OPPONENT_SLOTS}, got {value!r}")
    return int(value)


def observation_size(track_preview: int = 0, opponent_slots: int = 0) -> int:
    """How many features :class:`RelativeObservation` gives with these arguments (checked as it checks them)."""
    track_preview, opponent_slots = check_track_preview(track_preview), check_opponent_slots(opponent_slots)
    base = (
        len(EGO_FEATURE_NAMES) + len(OPPONENT_FEATURE_NAMES) * opponent_slots
        if opponent_slots
        else len(FEATURE_NAMES)
    )
    return base + (len(TRACK_FEATURE_NAMES) + track_preview if track_preview else 0)


def traffic_observation(obs: np.ndarray, config: ObservationScales, opponents: int, slots: int) -> np.ndarray:
    """The ``3 + 6 slots`` features of ``opponent_slots=slots`` (module table) of one physical
    observation of a race with ``opponents`` opponents (pure function)."""
    check_opponent_slots(slots)
    if slots < 1:
        raise ValueError("traffic_observation needs opponent_slots >= 1")
    if opponents < 1 or len(obs) < 4 + 4 * opponents:
        raise ValueError(
            f"a race with {opponents} opponent(s) has {4 + 4 * opponents} entries, got {len(obs)}"
        )
    s, d, phi, v = (float(z) for z in obs[:4])
    d_max = config.d_max
    cars = [tuple(float(z) for z in obs[4 + 4 * i : 8 + 4 * i]) for i in range(opponents)]
    nearest = sorted(range(opponents), key=lambda i: (abs(cars[i][0] - s), i))[:slots]
    out = np.zeros(len(EGO_FEATURE_NAMES) + len(OPPONENT_FEATURE_NAMES) * slots, dtype=np.float32)
    out[:3] = ((v - config.ev_v_ref) / 10.0, d / d_max, phi / 0.2)
    width = len(OPPONENT_FEATURE_NAMES)
    for j, i in enumerate(sorted(nearest, key=lambda i: (cars[i][0], i))):
        x, vx, y, vy = cars[i]
        out[3 + width * j : 3 + width * (j + 1)] = (
            (x - s) / 50.0, (vx - v) / 10.0, y / d_max, (y - d) / d_max, vy / 2.0, 1.0,
        )  # fmt: skip
    for j in range(len(nearest), slots):
        out[3 + width * j] = FEATURE_LIMIT  # an empty slot: nobody, far ahead
    return np.clip(out, -FEATURE_LIMIT, FEATURE_LIMIT)


def check_track_preview(value: object, minimum: int = 0) -> int:
    """``value`` (an int or numpy integer) as an int ``>= minimum``, else a ``ValueError`` naming
    ``track_preview``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"track_preview must be an int >= {minimum}, got {value!r}")
    return int(value)


def track_features(obs: np.ndarray, config: TrackScales, count: int) -> np.ndarray:
    """The ``3 + count`` road features of :class:`RelativeObservation` (module table; pure function)."""
    check_track_preview(count, minimum=1)
    s, d, v = float(obs[0]), float(obs[1]), float(obs[3])
    d_max, half = config.d_max, config.veh_width / 2.0
    out = np.zeros(3 + count, dtype=np.float32)
    if config.track == "straight":
        w_left = w_right = config.road_width / 2.0
        v_grip = config.ev_v_ref
    else:
        a_lat = config.ev_a_lat_max
        from gp_overtake_env.circuit import car_speed_profile  # lazy: the track data only for a circuit

        road, profile = car_speed_profile(
            config.track, np.inf if a_lat is None else float(a_lat), -float(config.ev_u_min[0]),
            max(float(config.ev_u_max[0]), 1e-3), max(config.ev_v_ref, 1e-3),
        )  # fmt: skip
        w_left, w_right = road.widths_at(s)
        # the profile at the node behind s: a step function, conservative for braking zones
        v_grip = float(profile[int((s % road.length) / road.ds) % len(profile)])
        out[3:] = KAPPA_SCALE * road.curvature_preview(s, count, PREVIEW_SPACING)
    out[:3] = ((w_left - half - d) / d_max, (w_right - half + d) / d_max, (v - v_grip) / 10.0)
    return np.clip(out, -FEATURE_LIMIT, FEATURE_LIMIT)


class RelativeObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Float32, translation-invariant, normalised observation (see the module table).

    ``track_preview``: the road features with that many curvature points (0: none).
    ``opponent_slots``: the several-opponent layout with that many slots (0: the one-opponent one).
    """

    def __init__(self, env: gym.Env, track_preview: int = 0, opponent_slots: int = 0) -> None:
        track_preview, opponent_slots = (
            check_track_preview(track_preview),
            check_opponent_slots(opponent_slots),
        )
        gym.utils.RecordConstructorArgs.__init__(
            self, track_preview=track_preview, opponent_slots=opponent_slots
        )
        gym.ObservationWrapper.__init__(self, env)
        if not isinstance(env.unwrapped, OvertakeEnv):
            raise TypeError(f"RelativeObservation wraps Overtake-v0, got {type(env.unwrapped).__name__}")
        self._overtake = env.unwrapped  # its config changes at each reset: read it per observation
        preview = self._overtake.config.obs_curvature_preview
        if preview:  # the view has its own road features; dropping the env's unseen would mislead
            raise ValueError(
                f"RelativeObservation builds its own road preview: pass track_preview={preview} "
                f"and leave the env's obs_curvature_preview at 0 (got obs_curvature_preview={preview})"
            )
        count = self._overtake.opponent_count
        if not opponent_slots and count != 1:
            raise ValueError(
                f"this env races {count} opponents: the one-opponent view cannot show them; "
                f"pass opponent_slots={min(count, MAX_OPPONENT_SLOTS)}"
            )
        self.track_preview = track_preview
        self.opponent_slots = opponent_slots
        size = observation_size(track_preview, opponent_slots)
        self.observation_space = spaces.Box(
            low=-FEATURE_LIMIT, high=FEATURE_LIMIT, shape=(size,), dtype=np.float32
        )

    def observation(self, observation: np.ndarray) -> np.ndarray:
        config = self._overtake.config
        if self.opponent_slots:
            count = self._overtake.opponent_count
            features = traffic_observation(observation, config, count, self.opponent_slots)
        else:
            features = relative_observation(observation, config)
        if not self.track_preview:
            return features
        return np.concatenate([features, track_features(observation, config, self.track_preview)])


def make_rl_env(
    scenario: str = "random",
    config: dict[str, Any] | None = None,
    track_preview: int = 0,
    opponent_slots: int = 0,
    **kwargs: Any,
) -> gym.Env:
    """``Overtake-v0`` with :class:`RelativeObservation` (``track_preview``, ``opponent_slots``) and
    ``RescaleAction`` to ``[-1, 1]``; ``kwargs`` go to ``gym.make`` (e.g. ``max_episode_steps``)."""
    env = gym.make("Overtake-v0", scenario=scenario, config=config, **kwargs)
    env = RelativeObservation(env, track_preview=track_preview, opponent_slots=opponent_slots)
    # Gymnasium documents (and accepts) Python floats here; its annotation lists only numpy types.
    return gym.wrappers.RescaleAction(env, min_action=-1.0, max_action=1.0)  # type: ignore[arg-type]
