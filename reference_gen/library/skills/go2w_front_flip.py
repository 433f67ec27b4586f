"""Go2-W Front Flip: a full 360 deg forward somersault, landing upright on all four wheels.

Skill (paper): "strong forward pitch momentum carries the robot fully airborne through a 360 deg
rotation about its lateral axis, landing upright with controlled impact".

Convention: R = Rz(yaw) Ry(pitch) Rx(roll), so a POSITIVE pitch turns the nose DOWN; a forward
flip is a pitch that grows from 0 to 2 pi. The orientation at pitch 2 pi equals the one at 0;
base_orientation keeps counting up so that consecutive keyframes differ by at most ~0.1 rad and
the quaternion interpolation between them cannot take the short way back.

Timeline (seconds):

    0.00 - 0.30  crouch
    0.30 - 0.55  launch: the rear legs drive the body forward over the front wheels (the rear
                 wheels leave the ground at 0.40 s, the pitch reaches 1.4 rad), then the front
                 legs push off; the body leaves with the flight velocity and pitch rate
    0.55 - ~1.10 flight (free fall), the legs tuck to spin faster, then stretch out
    ~1.10 - 1.40 landing: the rear wheels touch down with the nose 0.2 rad up and still
                 turning, the front wheels 0.05 s later; the legs absorb the fall and the
                 rotation
    ... - 1.65   stand still

Physics the reference respects:

* Free fall acts on the CENTRE OF MASS: in the air it follows z(t) = z0 + vz t - g t^2 / 2
  (g = 9.81) up to an apex at 0.80 m and down again, with a constant forward speed. The base
  origin is placed relative to it: where the centre of mass sits in the base frame was
  measured with MuJoCo for the standing, take-off, tucked and touchdown poses and is blended
  as the legs move (a fit of the resulting centre-of-mass height in the air gives g = 9.8).
* In the air the angular momentum is constant: the pitch rate is L / I, and I changes with the
  tuck (about 0.92 kg m^2 with the legs out and 0.52 tucked, both computed from the model), so
  the robot spins fastest in the middle of the flight (11.1 rad/s) and slowest at take-off
  and landing (6.2 rad/s).
* On the ground the wheel axles stay at fixed points of the world and the wheels roll without
  slipping as the calves tilt (no ``wheel_velocities``: the executor derives them); feet are planned
  in the world frame and expressed in the base frame with the inverse base pose. Airborne legs are
  carried by the body, fold, and finally drop vertically onto their landing footholds (zero
  horizontal speed at touchdown: no scuffing).
* The base's position, orientation and their rates are continuous across every phase
  boundary (cubic Hermite segments joined to the ballistic arc); the feet change speed
  abruptly only where physics does: at lift-off and at the landing impact.
"""

import math

import numpy as np

G = 9.81
WHEEL_RADIUS = 0.086

# --- timing -------------------------------------------------------------------------------
T_CROUCH = 0.30  # end of the crouch
T_REAR_LIFT = 0.40  # the rear wheels leave the ground
T_TAKEOFF = 0.55  # the front wheels leave the ground
T_LAND = 0.30  # the landing brings the body to rest in this time after touchdown

# --- key states of the centre of mass (world frame) and the pitch -------------------------
COM_STAND = 0.315  # m: the base origin is then at 0.40 (kinematic standing height 0.408)
COM_CROUCH = 0.245
X_TAKEOFF, Z_TAKEOFF, PITCH_TAKEOFF = 0.08, 0.53, 1.4
Z_APEX = 0.80  # centre of mass; the base origin peaks at 0.76 (limit 2 x 0.408 = 0.815 m)
Z_TOUCHDOWN = 0.31
PITCH_TOUCHDOWN = 2.0 * math.pi - 0.2  # nose 0.2 rad up at touchdown, still turning
VX = 0.8  # forward speed in the air, m/s

VZ_TAKEOFF = math.sqrt(2.0 * G * (Z_APEX - Z_TAKEOFF))  # ~2.3 m/s
T_FLIGHT = VZ_TAKEOFF / G + math.sqrt(2.0 * (Z_APEX - Z_TOUCHDOWN) / G)  # ~0.55 s
T_TOUCHDOWN = T_TAKEOFF + T_FLIGHT
VZ_TOUCHDOWN = VZ_TAKEOFF - G * T_FLIGHT  # negative: falling at ~3 m/s
X_TOUCHDOWN = X_TAKEOFF + VX * T_FLIGHT
X_FINAL = X_TOUCHDOWN + VX * T_LAND / 3.0  # where a cubic ease-out from VX to rest stops
DURATION = T_TOUCHDOWN + T_LAND + 0.25  # then hold the stance briefly
CYCLIC = False
AERIAL = True

# --- legs ----------------------------------------------------------------------------------
FOOT_X = (0.19, 0.19, -0.19, -0.19)  # nominal stance in the base frame, FL FR RL RR
FOOT_Y = (0.142, -0.142, 0.142, -0.142)
LIFT_TIME = (T_TAKEOFF, T_TAKEOFF, T_REAR_LIFT, T_REAR_LIFT)
# The nose is still a little up at touchdown: the rear wheels land first, the front ones as the
# rotation brings the nose down.
LAND_TIME = (T_TOUCHDOWN + 0.05, T_TOUCHDOWN + 0.05, T_TOUCHDOWN, T_TOUCHDOWN)
TUCK = np.array(
    [[0.12, 0.142, -0.15], [0.12, -0.142, -0.15], [-0.05, 0.142, -0.15], [-0.05, -0.142, -0.15]]
)  # legs folded in under the body (base frame)
T_FOLD = 0.25  # s to fold after lift-off
T_UNFOLD = 0.18  # s to stretch out; finished T_DROP before touchdown
T_DROP = 0.05  # s of vertical drop onto the landing footholds ...
DROP_SPEED = 2.5  # ... at this speed, m/s

# Pitch inertia of the whole robot about its centre of mass, kg m^2, computed with MuJoCo for
# the standing pose and for the tucked pose above.
INERTIA_OUT, INERTIA_TUCKED = 0.92, 0.52
# Where the centre of mass sits in the base frame (m), computed with MuJoCo for the poses the
# legs pass through: standing, at take-off (front legs stretched towards the ground, i.e.
# forward in the base frame), tucked, and at touchdown.
COM_STANDING = np.array([0.0, 0.0, -0.085])
COM_TAKEOFF = np.array([0.062, 0.0, -0.035])
COM_TUCKED = np.array([0.008, 0.0, -0.041])
COM_TOUCHDOWN = np.array([0.012, 0.0, -0.067])


def smooth(u):
    """Quintic ease 0 -> 1 on [0, 1] with zero slope and curvature at both ends; clamped."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def hermite(p0, v0, p1, v1, t, duration):
    """Cubic from (p0, rate v0) at t = 0 to (p1, rate v1) at t = duration; clamped."""
    s = min(max(t / duration, 0.0), 1.0)
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * p0 + h10 * duration * v0 + h01 * p1 + h11 * duration * v1


def tuck(t):
    """0 = legs out, 1 = tucked: fold after take-off, unfold before the landing (this sets the
    pitch inertia of the body; the rear legs, which land first, set the timing)."""
    fold = smooth((t - T_TAKEOFF) / T_FOLD)
    unfold = smooth((t - (T_TOUCHDOWN - T_DROP - T_UNFOLD)) / T_UNFOLD)
    return fold * (1.0 - unfold)


# Flight rotation: pitch(t) = PITCH_TAKEOFF + L * integral of dt / I(t). Tabulate the integral
# once and pick the angular momentum L that lands exactly at PITCH_TOUCHDOWN.
FLIGHT_T = np.linspace(T_TAKEOFF, T_TOUCHDOWN, 601)
INV_I = np.array([1.0 / (INERTIA_OUT + (INERTIA_TUCKED - INERTIA_OUT) * tuck(t)) for t in FLIGHT_T])
INTEGRAL = np.concatenate([[0.0], np.cumsum(0.5 * (INV_I[1:] + INV_I[:-1]) * np.diff(FLIGHT_T))])
MOMENTUM = (PITCH_TOUCHDOWN - PITCH_TAKEOFF) / INTEGRAL[-1]  # per unit I; ~6 rad/s legs out
RATE_TAKEOFF = MOMENTUM * INV_I[0]
RATE_TOUCHDOWN = MOMENTUM * INV_I[-1]


def com_state(t):
    """(x, z, pitch) of the centre of mass and the body's pitch at time t."""
    if t < T_CROUCH:
        return 0.0, hermite(COM_STAND, 0.0, COM_CROUCH, 0.0, t, T_CROUCH), 0.0
    if t < T_TAKEOFF:
        tl, dl = t - T_CROUCH, T_TAKEOFF - T_CROUCH
        return (
            hermite(0.0, 0.0, X_TAKEOFF, VX, tl, dl),
            hermite(COM_CROUCH, 0.0, Z_TAKEOFF, VZ_TAKEOFF, tl, dl),
            hermite(0.0, 0.0, PITCH_TAKEOFF, RATE_TAKEOFF, tl, dl),
        )
    if t < T_TOUCHDOWN:  # free fall
        tau = t - T_TAKEOFF
        return (
            X_TAKEOFF + VX * tau,
            Z_TAKEOFF + VZ_TAKEOFF * tau - 0.5 * G * tau * tau,
            PITCH_TAKEOFF + MOMENTUM * float(np.interp(t, FLIGHT_T, INTEGRAL)),
        )
    tau = t - T_TOUCHDOWN
    return (
        hermite(X_TOUCHDOWN, VX, X_FINAL, 0.0, tau, T_LAND),
        hermite(Z_TOUCHDOWN, VZ_TOUCHDOWN, COM_STAND, 0.0, tau, T_LAND),
        hermite(PITCH_TOUCHDOWN, RATE_TOUCHDOWN, 2.0 * math.pi, 0.0, tau, T_LAND),
    )


def com_in_base(t):
    """Centre of mass in the base frame: blended between the measured poses as the legs move."""
    if t < T_TAKEOFF:
        w = smooth((t - T_CROUCH) / (T_TAKEOFF - T_CROUCH))
        return (1.0 - w) * COM_STANDING + w * COM_TAKEOFF
    if t < T_TOUCHDOWN:
        fold = smooth((t - T_TAKEOFF) / T_FOLD)
        unfold = smooth((t - (T_TOUCHDOWN - T_DROP - T_UNFOLD)) / T_UNFOLD)
        in_air = (1.0 - fold) * COM_TAKEOFF + fold * COM_TUCKED
        return (1.0 - unfold) * in_air + unfold * COM_TOUCHDOWN
    w = smooth((t - T_TOUCHDOWN) / T_LAND)
    return (1.0 - w) * COM_TOUCHDOWN + w * COM_STANDING


def rotation(roll, pitch, yaw):
    """Rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll): base frame -> world frame."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def base_pose(t):
    """World position of the base origin and the rotation matrix of the base at time t."""
    x, z, pitch = com_state(t)
    r = rotation(0.0, pitch, 0.0)
    return np.array([x, 0.0, z]) - r @ com_in_base(t), r


def base_position(phi):
    return tuple(base_pose(phi * DURATION)[0])


def base_orientation(phi):
    """Pitch counts up through the whole turn (0 -> 2 pi); no roll, no yaw."""
    return (0.0, com_state(phi * DURATION)[2], 0.0)


def world_to_base(p_world, t):
    """Express a world-frame point in the base frame at time t (inverse base pose)."""
    b, r = base_pose(t)
    return r.T @ (np.asarray(p_world, dtype=float) - b)


def start_foothold(leg):
    """Where a wheel stands before the flip (world frame)."""
    return np.array([FOOT_X[leg], FOOT_Y[leg], WHEEL_RADIUS])


def landing_foothold(leg):
    """Where a wheel lands (world frame): its stance around the final base position, so the
    legs reach forward at touchdown and brake the forward speed."""
    return np.array([X_FINAL + FOOT_X[leg], FOOT_Y[leg], WHEEL_RADIUS])


def foot_base(leg, t):
    """Base-frame target of one wheel axle at time t."""
    lift, land = LIFT_TIME[leg], LAND_TIME[leg]
    if t <= lift:  # stance before the jump
        return world_to_base(start_foothold(leg), t)
    if t >= land:  # landed
        return world_to_base(landing_foothold(leg), t)
    # Airborne: carried by the body from where it left the ground, folding into the tuck ...
    fold = smooth((t - lift) / T_FOLD)
    carried = (1.0 - fold) * world_to_base(start_foothold(leg), lift) + fold * TUCK[leg]
    # ... then unfolding to where the foot must be when its final drop begins ...
    t_drop = land - T_DROP
    drop_start = landing_foothold(leg) + np.array([0.0, 0.0, DROP_SPEED * T_DROP])
    unfold = smooth((t - (t_drop - T_UNFOLD)) / T_UNFOLD)
    air = (1.0 - unfold) * carried + unfold * world_to_base(drop_start, t_drop)
    if t < t_drop:
        return air
    # ... and coming straight down onto the foothold (no horizontal speed at touchdown).
    drop = landing_foothold(leg) + np.array([0.0, 0.0, DROP_SPEED * (land - t)])
    w = smooth((t - t_drop) / (0.5 * T_DROP))
    return (1.0 - w) * air + w * world_to_base(drop, t)


def foot_positions(phi):
    t = phi * DURATION
    return np.array([foot_base(leg, t) for leg in range(4)])
