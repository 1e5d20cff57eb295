"""The UAV battery in joules: rotary-wing propulsion power, the work of climbing, the radio.

Propulsion power of a rotary-wing UAV in level flight at speed V (m/s), Zeng, Xu and Zhang,
"Energy Minimization for Wireless Communication With Rotary-Wing UAV", IEEE Trans. Wireless
Commun. 18(4), 2019, eq. (12):

    P(V) = P0 (1 + 3 V^2 / U_tip^2)                                  blade profile
         + Pi (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2)      induced
         + 1/2 d0 rho s A V^3                                        parasite

with P0 = delta / 8 rho s A Omega^3 R^3, Pi = (1 + k) W^(3/2) / sqrt(2 rho A), U_tip = Omega R and
v0 = sqrt(W / (2 rho A)) (the mean rotor induced velocity in hover). Table I of that paper
(the defaults of :class:`uavrl.core.config.EnergyConfig`) gives P0 = 79.86 W, Pi = 88.63 W, so hovering
costs P(0) = P0 + Pi = 168.49 W.

The model is for level flight; a climb of dh metres adds the work against gravity, m g dh = W dh
(the potential-energy term of Zeng and Zhang, "Energy-Efficient UAV Communication With Trajectory
Optimization", IEEE TWC 16(6), 2017); a descent recovers nothing (rotorcraft do not regenerate)
and is charged as hovering.

**Changes of velocity** (``energy.battery_model = rotary_wing_accel``). Eq. (12) prices steady
flight only, so a UAV that reverses every step is charged as if it cruised; at the dynamic tasks'
5 m/s a cruise step is cheaper than hovering and a back-and-forth "hold" would beat hovering
on energy, which no aircraft does. With this model every step also costs the kinetic energy of
its change of velocity, taken in the frame of the old velocity and never recovered:

    E_acc = 1/2 m |v_t - v_(t-1)|^2,    m = W / g,

where v_t is the step's velocity (the action's unit move times cell / step_s, zero when hovering
or blocked; a UAV starts an episode at rest). Starting from rest or stopping costs 1/2 m V^2, a
90-degree turn m V^2, a reversal 2 m V^2. This is the work of an impulsive velocity change
(the acceleration term m a.v of Zeng and Zhang's 2017 model, integrated, pays only the net
kinetic change and so nothing for a reversal; charging every change without regeneration is the
conservative reading for a rotorcraft, which brakes with its rotor). A back-and-forth hold then
costs, per step, P(V) step_s + 2 m V^2 + P_comm step_s, which at the dynamic tasks' numbers is
above hovering (:attr:`EnergyModel.dither_step_j`).

One step of the grid world lasts ``step_s`` seconds (:func:`step_duration_s`). A UAV that moves
one node horizontally flies V = cell / step_s for the whole step; a hovering, blocked or vertical
move is level flight at V = 0 (hover power); every step also draws the constant communication
power. So a step costs

    E = (P(V) + P_comm) step_s + W max(dh, 0)    joules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uavrl.core.config import Config, EnergyConfig
from uavrl.core.powers import payload_power_w
from uavrl.world.grid import ACTION_DELTAS

STANDARD_GRAVITY_MPS2 = 9.80665
"""g (m/s^2), the standard acceleration of gravity."""


@dataclass(frozen=True)
class RotaryWing:
    """Derived constants of the rotary-wing power model (SI units).

    Attributes:
        p0_w: blade profile power in hover, P0 (W).
        pi_w: induced power in hover, Pi (W).
        u_tip_mps: rotor blade tip speed, Omega R (m/s).
        v0_mps: mean rotor induced velocity in hover (m/s).
        parasite_w_per_m3s3: 1/2 d0 rho s A, so that the parasite power is this times V^3 (W s^3 / m^3).
        weight_n: W (N).
    """

    p0_w: float
    pi_w: float
    u_tip_mps: float
    v0_mps: float
    parasite_w_per_m3s3: float
    weight_n: float

    @classmethod
    def from_config(cls, cfg: EnergyConfig) -> RotaryWing:
        rho, s, a = cfg.air_density_kg_m3, cfg.rotor_solidity, cfg.rotor_disc_area_m2
        omega, r, w = cfg.blade_angular_velocity_rad_s, cfg.rotor_radius_m, cfg.weight_n
        return cls(
            p0_w=cfg.profile_drag_coefficient / 8.0 * rho * s * a * omega**3 * r**3,
            pi_w=(1.0 + cfg.induced_power_correction) * w**1.5 / math.sqrt(2.0 * rho * a),
            u_tip_mps=omega * r,
            v0_mps=math.sqrt(w / (2.0 * rho * a)),
            parasite_w_per_m3s3=0.5 * cfg.fuselage_drag_ratio * rho * s * a,
            weight_n=w,
        )

    @property
    def hover_power_w(self) -> float:
        """P(0) = P0 + Pi (W)."""
        return self.p0_w + self.pi_w

    def power_w(self, speed_mps: ArrayLike) -> NDArray[np.float64]:
        """Propulsion power P(V) (W) of level flight at ``speed_mps`` (m/s), eq. (12)."""
        v2 = np.asarray(speed_mps, dtype=float) ** 2
        v02 = self.v0_mps**2
        blade = self.p0_w * (1.0 + 3.0 * v2 / self.u_tip_mps**2)
        # sqrt(1 + x^2) - x with x = V^2 / (2 v0^2), written as 1 / (sqrt(1 + x^2) + x): no cancellation
        x = v2 / (2.0 * v02)
        induced = self.pi_w * np.sqrt(1.0 / (np.sqrt(1.0 + x * x) + x))
        parasite = self.parasite_w_per_m3s3 * v2**1.5
        return blade + induced + parasite


def step_duration_s(config: Config) -> float:
    """Simulated seconds of one step: ``world.step_duration_s``, else one grid cell at cruise speed."""
    if config.world.step_duration_s is not None:
        return float(config.world.step_duration_s)
    return config.uav.grid_cell_m / config.uav.speed_mps


def comm_power_w(config: Config) -> float:
    """The radio payload's power (W): ``energy.comm_power_w``, or with ``energy.comm_power_model:
    earth_pico`` the EARTH model's 6.8 W + 4.0 x ``uav.tx_power_w`` (:mod:`uavrl.core.powers`)."""
    if config.energy.comm_power_model == "earth_pico":
        return payload_power_w(config.uav.tx_power_w)
    return config.energy.comm_power_w


@dataclass(frozen=True)
class EnergyModel:
    """What each step costs each UAV (J), for one configuration.

    Attributes:
        rotor: the propulsion model.
        step_s: duration of one step (s).
        cell_m: grid cell (m): the length of one horizontal or vertical move.
        comm_power_w: the radio payload's constant power (W).
        battery_j: a full battery (J).
        acceleration: whether velocity changes cost their kinetic energy (``rotary_wing_accel``).
    """

    rotor: RotaryWing
    step_s: float
    cell_m: float
    comm_power_w: float
    battery_j: float
    acceleration: bool = False

    @classmethod
    def from_config(cls, config: Config) -> EnergyModel:
        return cls(
            rotor=RotaryWing.from_config(config.energy),
            step_s=step_duration_s(config),
            cell_m=config.uav.grid_cell_m,
            comm_power_w=comm_power_w(config),
            battery_j=config.energy.battery_j,
            acceleration=config.energy.battery_model == "rotary_wing_accel",
        )

    @property
    def mass_kg(self) -> float:
        """m = W / g (kg), g = 9.80665 m/s^2."""
        return self.rotor.weight_n / STANDARD_GRAVITY_MPS2

    @property
    def move_speed_mps(self) -> float:
        """Speed of a horizontal one-node move: cell / step_s (m/s)."""
        return self.cell_m / self.step_s

    @property
    def hover_step_j(self) -> float:
        """Energy of a step spent hovering (or blocked, or descending) (J)."""
        return (self.rotor.hover_power_w + self.comm_power_w) * self.step_s

    @property
    def cruise_step_j(self) -> float:
        """Energy of a horizontal one-node move (J)."""
        return (float(self.rotor.power_w(self.move_speed_mps)) + self.comm_power_w) * self.step_s

    @property
    def climb_step_j(self) -> float:
        """Energy of a one-node climb: hover power over the step plus W * cell (J)."""
        return self.hover_step_j + self.rotor.weight_n * self.cell_m

    def action_energy_j(self) -> NDArray[np.float64]:
        """(7,) energy (J) of each action when the UAV actually moves (a blocked move hovers)."""
        dz = ACTION_DELTAS[:, 2]
        horizontal = (ACTION_DELTAS[:, 0] != 0) | (ACTION_DELTAS[:, 1] != 0)
        return np.where(
            horizontal, self.cruise_step_j, np.where(dz > 0, self.climb_step_j, self.hover_step_j)
        )

    def velocity_mps(self, actions: NDArray[np.int64], moved: NDArray[np.bool_]) -> NDArray[np.float64]:
        """(N, 3) each UAV's velocity over the step (m/s): its move over step_s, zero if it did not move."""
        v = ACTION_DELTAS[np.asarray(actions, dtype=np.int64)] * (self.cell_m / self.step_s)
        return np.where(np.asarray(moved, dtype=bool)[:, None], v, 0.0)

    def acceleration_j(
        self, before_mps: NDArray[np.float64], after_mps: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """(N,) 1/2 m |v_after - v_before|^2 (J): the kinetic energy of each velocity change."""
        dv = np.asarray(after_mps, dtype=float) - np.asarray(before_mps, dtype=float)
        return 0.5 * self.mass_kg * (dv * dv).sum(axis=-1)

    def step_energy_j(
        self,
        actions: NDArray[np.int64],
        moved: NDArray[np.bool_],
        previous_velocity_mps: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """(N,) energy (J) each UAV spent on one step: its action's cost if it moved, else hover;
        with :attr:`acceleration`, plus the kinetic energy of its change from
        ``previous_velocity_mps`` ((N, 3) m/s, the last step's :meth:`velocity_mps`; rest if None)."""
        moved = np.asarray(moved, dtype=bool)
        spent = np.where(moved, self.action_energy_j()[actions], self.hover_step_j)
        if self.acceleration:
            before = np.zeros((len(spent), 3)) if previous_velocity_mps is None else previous_velocity_mps
            spent = spent + self.acceleration_j(before, self.velocity_mps(actions, moved))
        return spent

    @property
    def dither_step_j(self) -> float:
        """Energy of one step of a back-and-forth hold (a horizontal move reversing the last) (J)."""
        v = self.move_speed_mps
        reversal = 2.0 * self.mass_kg * v * v if self.acceleration else 0.0
        return self.cruise_step_j + reversal

    def endurance_steps(self) -> float:
        """Steps a full battery lasts hovering (the longest any policy can last)."""
        return self.battery_j / self.hover_step_j


def max_endurance_speed_mps(rotor: RotaryWing, v_max_mps: float = 60.0) -> float:
    """The speed that minimises P(V) (the maximum-endurance speed V_me), by bounded search (m/s)."""
    from scipy.optimize import minimize_scalar

    res = minimize_scalar(lambda v: float(rotor.power_w(v)), bounds=(0.0, v_max_mps), method="bounded")
    return float(res.x)


def max_range_speed_mps(rotor: RotaryWing, v_max_mps: float = 60.0) -> float:
    """The speed that minimises the energy per metre P(V) / V (the maximum-range speed V_mr) (m/s)."""
    from scipy.optimize import minimize_scalar

    res = minimize_scalar(lambda v: float(rotor.power_w(v)) / v, bounds=(0.5, v_max_mps), method="bounded")
    return float(res.x)
