"""One control step of a DEC chain: a pass down, then a pass up (cost O(N)).

:func:`chain_step` wires the per-module math of :mod:`declab.dec.kernels`
exactly as the paper's Tables I and II wire the modules: the pass down carries
the vestibular space reference, COM, mass and inertia from the head towards the
support (eqs. 4-5, 9, 12, 18-20); the pass up carries the support tilt estimate
and the joint angles from the support to the head (eq. 6 and up-channelling),
and every module computes its estimates and servo torque. It is plain Python
(the reference path) and is compiled unchanged by numba (the fast path).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from declab.dec.kernels import (
    activation,
    com_above_unit,
    com_angle_rate,
    contact_torque,
    deadzone,
    fuse,
    gravity_torque,
    head_pitch,
    inertia_above,
    inertial_torque,
    jitable,
    jitable_inline,
    lowpass,
    passive_torque,
    self_acceleration,
    specific_force_to_world,
    visual_support_tilt,
)
from declab.dec.layout import (
    CH_A,
    CH_C,
    CH_G,
    CH_TV,
    CH_TX,
    CH_VV,
    CH_VX,
    CH_Y,
    CH_YD,
    NNOISE0,
    NOISE_ANGLE,
    NOISE_AX,
    NOISE_AZ,
    NOISE_GYRO,
    NSENS0,
    P_DEL,
    P_DERIV_A,
    P_DPAS,
    P_DSERVO,
    P_EN,
    P_GAIN,
    P_H,
    P_I,
    P_KD,
    P_KI,
    P_KP,
    P_KPAS,
    P_L,
    P_LPA,
    P_M,
    P_MGH,
    P_MUSCLE,
    P_TARGET,
    P_THR,
    P_VDEL,
    P_VEN,
    P_VLPA,
    P_VTHR,
    P_VW,
    R_ACCEL,
    R_CONTACT,
    R_EST_ACCEL,
    R_EST_CONTACT,
    R_EST_GRAVITY,
    R_EST_TILT,
    R_GRAVITY,
    R_PASSIVE,
    R_SERVO,
    R_TILT,
    S_ALPHA,
    S_H_PREV,
    S_INT,
    S_LP_A,
    S_LP_C,
    S_LP_G,
    S_MU,
    S_TAU_A,
    S_TILT_V,
    S_TILT_X,
    S_VIS_V,
    S_VIS_X,
    S_W_PREV,
    SENS_AX,
    SENS_AZ,
    SENS_GYRO,
    SENS_QW,
    SENS_QX,
    SENS_QY,
    SENS_QZ,
    STATUS_FELL,
    STATUS_OK,
    STATUS_UNSTABLE,
    W_ASP,
    W_ASX,
    W_ASZ,
    W_CDX,
    W_CDZ,
    W_CX,
    W_CZ,
    W_JUP,
    W_MUP,
    W_Q,
    W_QD,
    W_TAU,
    W_WSP,
)

__all__ = ["chain_step", "finish_step", "module_down", "module_up", "read_sensors"]

Array = NDArray[np.float64]

# estimate indices into the P_* estimate blocks
E_TILT, E_GRAVITY, E_ACCEL, E_CONTACT = 0, 1, 2, 3


@jitable
def _delayed(B: Array, j: int, ch: int, wpos: int, steps: float) -> float:
    """Channel ``ch`` of module ``j`` as written ``steps`` control steps ago.

    ``0 <= steps < B.shape[1]``, a power of two (:class:`~declab.dec.module.
    ControllerArrays`), so the ring index ``(wpos - steps) mod length`` is a
    bit mask: no integer division (the compiled step's costliest
    instruction) and no branch.
    """
    return B[j, (wpos - int(steps)) & (B.shape[1] - 1), ch]


@jitable_inline
def module_down(
    j: int,
    k: int,
    rate: float,
    P: Array,
    S: Array,
    W: Array,
    a_sp: float,
    s_sp: float,
    c_sp: float,
    w_sp: float,
    m_next: float,
    cx_next: float,
    cz_next: float,
    cdx_next: float,
    cdz_next: float,
    jc_next: float,
    asx_next: float,
    asz_next: float,
) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """Module ``j``'s part of the pass down (Table I inputs from the module above).

    Args:
        rate: ``1 / dt``, the control rate, 1/s (a product is cheaper than a
            quotient in the compiled step).
        a_sp, w_sp: This module's link angle in space and its rate, rad, rad/s:
            the vestibular head signals for the top module, else the
            down-channelled ``alpha^SPACE-DOWN`` from the module above.
        s_sp, c_sp: ``sin(a_sp)``, ``cos(a_sp)`` (the caller's: the top
            module's are the head's, already needed for the accelerometer).
        m_next, cx_next, ... : ``m^UP``, ``CoM`` (position, velocity), ``J^UP*``
            and ``a^SELF`` of the module above (zeros for the top module).

    Returns:
        Table II outputs to the module below: ``(alpha_down, omega_down, m_up,
        cx, cz, cdx, cdz, jc, asx, asz)``; ``alpha_down`` is the link below's
        space angle (eq. 5) and ``omega_down`` its rate (eq. 4).
    """
    W[j, W_ASP] = a_sp
    W[j, W_WSP] = w_sp
    # Link angular acceleration (port a^ang): filtered backward difference.
    if k == 0:
        S[j, S_W_PREV] = w_sp
    S[j, S_ALPHA] = lowpass(S[j, S_ALPHA], (w_sp - S[j, S_W_PREV]) * rate, P[j, P_DERIV_A])
    S[j, S_W_PREV] = w_sp
    m_up, cx, cz, cdx, cdz = com_above_unit(  # eq. (9)
        P[j, P_M],
        P[j, P_L],
        P[j, P_H],
        s_sp,
        c_sp,
        w_sp,
        m_next,
        cx_next,
        cz_next,
        cdx_next,
        cdz_next,
    )
    jc = inertia_above(  # eqs. (18)-(19)
        P[j, P_M],
        P[j, P_L],
        P[j, P_H],
        P[j, P_I],
        s_sp,
        c_sp,
        m_next,
        cx_next,
        cz_next,
        jc_next,
        cx,
        cz,
    )
    asx, asz = self_acceleration(P[j, P_L], s_sp, c_sp, w_sp, S[j, S_ALPHA], asx_next, asz_next)
    W[j, W_MUP] = m_up
    W[j, W_CX] = cx
    W[j, W_CZ] = cz
    W[j, W_CDX] = cdx
    W[j, W_CDZ] = cdz
    W[j, W_JUP] = jc + m_up * (cx * cx + cz * cz)  # eq. (20)
    W[j, W_ASX] = asx  # eq. (12)
    W[j, W_ASZ] = asz
    alpha_down = a_sp - W[j, W_Q]  # eq. (5)
    omega_down = w_sp - W[j, W_QD]  # eq. (4)
    return alpha_down, omega_down, m_up, cx, cz, cdx, cdz, jc, asx, asz


@jitable_inline
def module_up(
    j: int,
    k: int,
    wpos: int,
    dt: float,
    rate: float,
    g: float,
    P: Array,
    S: Array,
    B: Array,
    W: Array,
    alpha_sup: float,
    omega_sup: float,
    q_below: float,
    qd_below: float,
    ax_v: float,
    az_v: float,
    sp: float,
    spd: float,
    R: Array,
) -> tuple[float, float]:
    """Module ``j``'s part of the pass up: its four estimates and its servo.

    Args:
        wpos: The ring buffers' write position, ``k mod B.shape[1]`` (the
            same for every module, so the chain computes it once).
        dt, rate: The control period, s, and its inverse, 1/s.
        alpha_sup, omega_sup: The support's (lowest link's) space angle and
            rate from vestibular down-channelling, eqs. (4), (6).
        q_below, qd_below: Sum of the joint angles/rates below this joint: the
            up-channelled part of ``alpha^SPACE`` from the module below.
        ax_v, az_v: Vestibular head linear acceleration in world, m/s^2.
        sp, spd: Voluntary set point (rad) and its rate (rad/s).

    Writes this module's torque parts and estimates into ``R[j]``.

    Returns:
        ``(q_sum, qd_sum)``: the joint sums including this joint, for the
        module above (Table II, up-channelled ``alpha^SPACE``).
    """
    q, qd = W[j, W_Q], W[j, W_QD]
    q_sum = q_below + q
    qd_sum = qd_below + qd
    m_up, cx, cz = W[j, W_MUP], W[j, W_CX], W[j, W_CZ]
    mgh = P[j, P_MGH]
    per_mgh = 1.0 / mgh  # angle equivalents: torque / (m g h), eq. (8)
    target = int(P[j, P_TARGET])

    # Controlled variable relative to the support (proprioceptive part).
    if target == 0:  # joint angle
        y, yd = q, qd
    elif target == 1:  # orientation of this module's link
        y, yd = q_sum, qd_sum
    else:  # orientation of the COM above the joint
        y = np.arctan2(cx, cz) - alpha_sup
        yd = com_angle_rate(cx, cz, W[j, W_CDX], W[j, W_CDZ]) - omega_sup
    use_tilt = 0.0 if target == 0 else 1.0

    # (I) support tilt: dead zone + gain on the support's angular velocity,
    # then integration (Sec. III.I, eqs. 4-6); the low-pass acts before the
    # integrator, so position and velocity channels stay consistent.
    v = 0.0
    if P[j, P_EN + E_TILT] > 0.5:
        v = P[j, P_GAIN + E_TILT] * deadzone(omega_sup, P[j, P_THR + E_TILT])
    S[j, S_TILT_V] = lowpass(S[j, S_TILT_V], v, P[j, P_LPA + E_TILT])
    S[j, S_TILT_X] += dt * S[j, S_TILT_V]

    # (I') visual space reference (eyes open): the earth-fixed scene gives the
    # head's orientation in space, down-channelled to the support as the
    # vestibular signal is (eqs. 4-6): a *position* cue of the support tilt,
    # with its own dead zone, low-pass and delay; weighted against the
    # vestibular estimate (sensory reweighting), see visual_support_tilt.
    w_v = P[j, P_VW] if P[j, P_VEN] > 0.5 else 0.0
    vx, vv = visual_support_tilt(alpha_sup, omega_sup, P[j, P_VTHR])
    S[j, S_VIS_X] = lowpass(S[j, S_VIS_X], vx, P[j, P_VLPA])
    S[j, S_VIS_V] = lowpass(S[j, S_VIS_V], vv, P[j, P_VLPA])

    # (II) gravity as angle equivalent tau_g / (m g h) (eqs. 7-8), fused with
    # the prediction of a voluntary movement at unity gain (Sec. V): threshold
    # and gain act on the unpredicted part only.
    tau_g = gravity_torque(m_up, cx, g)
    e_g = 0.0
    if P[j, P_EN + E_GRAVITY] > 0.5:
        unpredicted = tau_g * per_mgh - sp
        e_g = sp + P[j, P_GAIN + E_GRAVITY] * deadzone(unpredicted, P[j, P_THR + E_GRAVITY])
    S[j, S_LP_G] = lowpass(S[j, S_LP_G], e_g, P[j, P_LPA + E_GRAVITY])

    # (III) linear acceleration of this joint: vestibular minus self-produced
    # head acceleration (eq. 11), as torque on the mass above (eq. 13).
    tau_acc = inertial_torque(m_up, cx, cz, ax_v - W[j, W_ASX], az_v - W[j, W_ASZ])
    e_a = 0.0
    if P[j, P_EN + E_ACCEL] > 0.5:
        e_a = P[j, P_GAIN + E_ACCEL] * deadzone(tau_acc * per_mgh, P[j, P_THR + E_ACCEL])
    S[j, S_LP_A] = lowpass(S[j, S_LP_A], e_a, P[j, P_LPA + E_ACCEL])

    # (IV) contact force: rate of angular momentum above the joint (eq. 17)
    # minus the known torques (eqs. 15-16).
    h_mom = W[j, W_JUP] * W[j, W_WSP]
    if k == 0:
        S[j, S_H_PREV] = h_mom
    S[j, S_TAU_A] = lowpass(S[j, S_TAU_A], (h_mom - S[j, S_H_PREV]) * rate, P[j, P_DERIV_A])
    S[j, S_H_PREV] = h_mom
    tau_p = passive_torque(P[j, P_KPAS], P[j, P_DPAS], q, qd)
    tau_ext = contact_torque(S[j, S_TAU_A], W[j, W_TAU], tau_p, tau_g, tau_acc)
    e_c = 0.0
    if P[j, P_EN + E_CONTACT] > 0.5:
        e_c = P[j, P_GAIN + E_CONTACT] * deadzone(tau_ext * per_mgh, P[j, P_THR + E_CONTACT])
    S[j, S_LP_C] = lowpass(S[j, S_LP_C], e_c, P[j, P_LPA + E_CONTACT])

    # The estimates as this module sees them (processed, before their delays).
    R[j, R_EST_TILT] = fuse(S[j, S_TILT_X], S[j, S_VIS_X], w_v) + q_below
    R[j, R_EST_GRAVITY] = S[j, S_LP_G] * mgh
    R[j, R_EST_ACCEL] = S[j, S_LP_A] * mgh
    R[j, R_EST_CONTACT] = S[j, S_LP_C] * mgh

    # Exact transport delays: ring buffers of whole control steps.
    B[j, wpos, CH_Y] = y
    B[j, wpos, CH_YD] = yd
    B[j, wpos, CH_TX] = S[j, S_TILT_X]
    B[j, wpos, CH_TV] = S[j, S_TILT_V]
    B[j, wpos, CH_G] = S[j, S_LP_G]
    B[j, wpos, CH_A] = S[j, S_LP_A]
    B[j, wpos, CH_C] = S[j, S_LP_C]
    B[j, wpos, CH_VX] = S[j, S_VIS_X]
    B[j, wpos, CH_VV] = S[j, S_VIS_V]
    y_d = _delayed(B, j, CH_Y, wpos, P[j, P_DSERVO])
    yd_d = _delayed(B, j, CH_YD, wpos, P[j, P_DSERVO])
    tx_d = use_tilt * fuse(
        _delayed(B, j, CH_TX, wpos, P[j, P_DEL + E_TILT]),
        _delayed(B, j, CH_VX, wpos, P[j, P_VDEL]),
        w_v,
    )
    tv_d = use_tilt * fuse(
        _delayed(B, j, CH_TV, wpos, P[j, P_DEL + E_TILT]),
        _delayed(B, j, CH_VV, wpos, P[j, P_VDEL]),
        w_v,
    )
    g_d = _delayed(B, j, CH_G, wpos, P[j, P_DEL + E_GRAVITY])
    a_d = _delayed(B, j, CH_A, wpos, P[j, P_DEL + E_ACCEL])
    c_d = _delayed(B, j, CH_C, wpos, P[j, P_DEL + E_CONTACT])

    # Servo (Sec. II.A): the DEC loop (C) commands the servo (A): the torque
    # estimates' angle equivalents shift its set point, so P acts on
    # set point - controlled variable in space - estimates. I and D act on the
    # servo's own tracking error in space coordinates (the tilt estimate
    # upgrades the servo to space, Sec. III.I): integrating the torque
    # estimates too would pull a voluntary lean back to G sp / (1 + G).
    kp, kd = P[j, P_KP], P[j, P_KD]
    S[j, S_INT] += dt * (sp - y_d - tx_d)
    servo = kp * (sp - y_d) + kd * (spd - yd_d) + P[j, P_KI] * S[j, S_INT]
    # Muscle activation dynamics: each active part's torque follows its
    # neural command through the same first-order low-pass (a linear filter
    # of every part is the filter of their sum, the joint torque).
    am = P[j, P_MUSCLE]
    R[j, R_SERVO] = S[j, S_MU] = activation(S[j, S_MU], servo, am)
    R[j, R_TILT] = S[j, S_MU + 1] = activation(S[j, S_MU + 1], -kp * tx_d - kd * tv_d, am)
    R[j, R_GRAVITY] = S[j, S_MU + 2] = activation(S[j, S_MU + 2], -kp * g_d, am)
    R[j, R_ACCEL] = S[j, S_MU + 3] = activation(S[j, S_MU + 3], -kp * a_d, am)
    R[j, R_CONTACT] = S[j, S_MU + 4] = activation(S[j, S_MU + 4], -kp * c_d, am)
    return q_sum, qd_sum


@jitable_inline
def read_sensors(
    g: float, sens: Array, noise: Array, W: Array
) -> tuple[float, float, float, float, float, float]:
    """Sensor vector (+ noise) into the modules' proprioceptive rows of ``W``.

    Returns the vestibular signals ``(head angle rad, its sine and cosine,
    head angular velocity rad/s, head acceleration x, z in world m/s^2)``.
    """
    n = W.shape[0]
    theta_h = head_pitch(sens[SENS_QW], sens[SENS_QX], sens[SENS_QY], sens[SENS_QZ])
    theta_h += noise[NOISE_ANGLE]
    s_h, c_h = np.sin(theta_h), np.cos(theta_h)
    omega_h = sens[SENS_GYRO] + noise[NOISE_GYRO]
    ax_v, az_v = specific_force_to_world(
        s_h, c_h, sens[SENS_AX] + noise[NOISE_AX], sens[SENS_AZ] + noise[NOISE_AZ], g
    )
    for j in range(n):
        W[j, W_Q] = sens[NSENS0 + j] + noise[NNOISE0 + j]
        W[j, W_QD] = sens[NSENS0 + n + j] + noise[NNOISE0 + n + j]
        W[j, W_TAU] = sens[NSENS0 + 2 * n + j] + noise[NNOISE0 + 2 * n + j]
    return theta_h, s_h, c_h, omega_h, ax_v, az_v


@jitable_inline
def chain_step(
    k: int,
    dt: float,
    g: float,
    P: Array,
    S: Array,
    B: Array,
    W: Array,
    sens: Array,
    noise: Array,
    sp: Array,
    spd: Array,
    R: Array,
) -> None:
    """Run every module once for control step ``k`` (period ``dt`` s).

    Wires the modules as Tables I and II do: a pass down from the head (the
    vestibular space reference) to the support, then a pass up. Writes each
    module's torque parts and estimates to ``R`` (see
    :mod:`declab.dec.layout`); the passive column is :func:`passive_step`'s.

    Args:
        sens: Raw sensor vector; noise: the noise to add to it (layout).
        sp, spd: Voluntary set point per module (rad) and its rate, (N,).
    """
    n = P.shape[0]
    rate = 1.0 / dt
    wpos = k & (B.shape[1] - 1)  # k mod the buffers' power-of-two length
    a_sp, s_sp, c_sp, w_sp, ax_v, az_v = read_sensors(g, sens, noise, W)
    m_up, cx, cz, cdx, cdz, jc, asx, asz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for j in range(n - 1, -1, -1):
        if j < n - 1:  # the top link's are the head's
            s_sp, c_sp = np.sin(a_sp), np.cos(a_sp)
        a_sp, w_sp, m_up, cx, cz, cdx, cdz, jc, asx, asz = module_down(
            j, k, rate, P, S, W, a_sp, s_sp, c_sp, w_sp, m_up, cx, cz, cdx, cdz, jc, asx, asz
        )
    alpha_sup, omega_sup = a_sp, w_sp  # eq. (6): the support in space
    q_sum, qd_sum = 0.0, 0.0
    for j in range(n):
        q_sum, qd_sum = module_up(
            j,
            k,
            wpos,
            dt,
            rate,
            g,
            P,
            S,
            B,
            W,
            alpha_sup,
            omega_sup,
            q_sum,
            qd_sum,
            ax_v,
            az_v,
            sp[j],
            spd[j],
            R,
        )


@jitable_inline
def finish_step(
    P: Array, R: Array, q: Array, qd: Array, support_tilt: float, fall_angle: float, tau: Array
) -> int:
    """Active torque per joint, the passive torque for the record, fall check.

    ``tau`` (N,) receives the actively produced torque ``T_a`` (servo plus
    estimates), N m. The passive torque (eq. 3) is the body's: the simulation
    hands it to the physics engine as joint stiffness and damping (integrated
    implicitly); here it is only computed from the true joint state ``q``,
    ``qd`` for the record (``R[:, R_PASSIVE]``).

    Returns:
        OK, FELL (a link's space angle beyond ``fall_angle``) or UNSTABLE
        (a non-finite torque or angle).
    """
    n = P.shape[0]
    status = STATUS_OK
    angle = support_tilt
    for j in range(n):
        R[j, R_PASSIVE] = passive_torque(P[j, P_KPAS], P[j, P_DPAS], q[j], qd[j])
        tau[j] = R[j, R_SERVO] + R[j, R_TILT] + R[j, R_GRAVITY] + R[j, R_ACCEL] + R[j, R_CONTACT]
        angle += q[j]
        if not (np.isfinite(tau[j]) and np.isfinite(angle)):
            return STATUS_UNSTABLE
        if abs(angle) > fall_angle:
            status = STATUS_FELL
    return status
