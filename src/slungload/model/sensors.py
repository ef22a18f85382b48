"""On-board navigation sensors of one vehicle (paper Section 3.1).

What the flight stack gets (:class:`~slungload.control.interfaces.VehicleMeasurement`):

- attitude: the true 3-2-1 Euler angles plus zero-mean Gaussian noise, sigma_alpha = 0.5 deg
  on each angle, turned back into a quaternion;
- body rates: the true rates plus Gaussian noise, sigma_omega = 0.1 deg/s on each axis;
- position and velocity: those of the on-board computer, mounted at STA = BL = 0, WL = 0.15 m
  with axes along the body axes, i.e. r_s = 0.30 m above the CG (WL_CG = -0.15 m):
      p_s = p + R r_s,   v_s = v + R (omega x r_s),
  taken by the stack for the CG's ("sensor positioning errors" in the paper). With
  ``SensorParams.lever_arm_correction`` the lever arm is compensated and the stack gets p, v.
  Optional white noise (position_noise, velocity_noise; zero in the paper) is added on top;
- acceleration: the kinematic acceleration of the same point,
      a_s = a + R (omega_dot x r_s + omega x (omega x r_s)),
  noise-free (the paper does not model accelerometer noise).

Each call draws exactly 12 standard normals (3 Euler, 3 rate, 3 position, 3 velocity) from the
Generator given to :meth:`VehicleSensors.reset`, whatever the sigmas are, so changing one
noise level does not reshuffle the others.

:class:`PayloadSensor` is what one vehicle's cooperative layer knows of the load when
``sensors.payload_source = "onboard"`` (Remark 1: the swing state is estimated on board each
vehicle): the load's true position and velocity, fresh, plus optional white Gaussian noise
(``payload_pos_noise_m``, ``payload_vel_noise_m_s``; zero by default, Assumption 1 read
literally). Each call draws exactly 6 standard normals (3 position, 3 velocity) from its own
Generator when either sigma is non-zero, whatever the other is; with both zero it draws none
(there is nothing to add, and no other consumer shares the stream).
"""
from __future__ import annotations

import numpy as np

from slungload.control.interfaces import VehicleMeasurement
from slungload.model.rigidbody import euler_to_quat, quat_to_euler, quat_to_rotmat
from slungload.scenario.spec import SensorParams

N_DRAWS = 12  # standard normals per measurement
N_PAYLOAD_DRAWS = 6  # standard normals per on-board load measurement


class VehicleSensors:
    """Noisy, offset navigation solution of one vehicle.

    Parameters
    ----------
    params : SensorParams
    r_sensor_b : ndarray, shape (3,)  [m]  sensor position relative to the CG, body FRD
        (``VehicleParams.sensor_b``)
    """

    def __init__(self, params: SensorParams, r_sensor_b):
        self.params = params
        self.r_sensor_b = np.asarray(r_sensor_b, dtype=float).copy()
        on = 1.0 if params.enabled else 0.0
        self.sigma = on * np.repeat([np.deg2rad(params.euler_noise_deg), np.deg2rad(params.rate_noise_deg_s),
                                     params.position_noise, params.velocity_noise], 3)
        self.rng: np.random.Generator | None = None

    @classmethod
    def for_scenario(cls, scenario) -> "VehicleSensors":
        return cls(scenario.sensors, scenario.vehicle.sensor_b)

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def measure(self, t: float, p, v, q, omega_b, a=None, omega_dot_b=None) -> VehicleMeasurement:
        """Measurement of the true state.

        Parameters
        ----------
        t : float  [s]
        p, v : ndarray, shape (3,)  CG position [m], velocity [m/s], NED
        q : ndarray, shape (4,)  body->NED (w, x, y, z)
        omega_b : ndarray, shape (3,)  [rad/s]
        a : ndarray, shape (3,)  [m/s^2]  CG acceleration, NED (zeros if None)
        omega_dot_b : ndarray, shape (3,)  [rad/s^2]  (zeros if None)
        """
        if self.rng is None:
            raise RuntimeError("VehicleSensors.measure before reset(rng)")
        eta = self.rng.standard_normal(N_DRAWS) * self.sigma
        p = np.asarray(p, float)
        v = np.asarray(v, float)
        w = np.asarray(omega_b, float)
        a = np.zeros(3) if a is None else np.asarray(a, float)
        wd = np.zeros(3) if omega_dot_b is None else np.asarray(omega_dot_b, float)
        R = quat_to_rotmat(np.asarray(q, float))
        if self.params.lever_arm_correction:
            p_s, v_s, a_s = p, v, a
        else:
            r = self.r_sensor_b
            p_s = p + R @ r
            v_s = v + R @ np.cross(w, r)
            a_s = a + R @ (np.cross(wd, r) + np.cross(w, np.cross(w, r)))
        euler = quat_to_euler(q) + eta[0:3]
        return VehicleMeasurement(t=float(t), p=p_s + eta[6:9], v=v_s + eta[9:12],
                                  q=euler_to_quat(*euler), omega_b=w + eta[3:6], a=np.array(a_s, dtype=float))



class PayloadSensor:
    """One vehicle's on-board measurement of the load's state (``payload_source = "onboard"``).

    Parameters
    ----------
    params : SensorParams  (``payload_pos_noise_m``, ``payload_vel_noise_m_s``; ``enabled = false``
        silences them as it does every other noise)
    """

    def __init__(self, params: SensorParams):
        self.params = params
        on = 1.0 if params.enabled else 0.0
        self.sigma = on * np.repeat([params.payload_pos_noise_m, params.payload_vel_noise_m_s], 3)
        self.noisy = bool(np.any(self.sigma > 0))  # False: the measurement is the true state, no draws
        self.rng: np.random.Generator | None = None

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def measure(self, r_load, v_load) -> tuple[np.ndarray, np.ndarray]:
        """(r_l + n_r, v_l + n_v): the load's position [m] and velocity [m/s], NED, as this
        vehicle senses them now (6 standard normals drawn per call when it is noisy)."""
        if self.rng is None:
            raise RuntimeError("PayloadSensor.measure before reset(rng)")
        if not self.noisy:
            return np.array(r_load, dtype=float), np.array(v_load, dtype=float)
        eta = self.rng.standard_normal(N_PAYLOAD_DRAWS) * self.sigma
        return np.asarray(r_load, float) + eta[0:3], np.asarray(v_load, float) + eta[3:6]
