"""Column layout of the controller's preallocated arrays (compile-time constants).

The chain's step function works on a handful of 2-D float arrays so that the
same code runs interpreted and compiled without per-step allocation:

* ``P`` (N, NP): static parameters per module (absolute SI values).
* ``S`` (N, NS): persistent state per module (integrators, filters).
* ``B`` (N, LB, NCH): delay ring buffers per module (a step's channels
  side by side, so that writing them touches one cache line).
* ``W`` (N, NW): per-step scratch (down-channelled signals).
* ``R`` (N, NR): per-step outputs to record (torque parts, estimates).
* sensor vector (NSENS0 + 3N,): raw sensor values in the order below.
* noise vector (NNOISE0 + 3N,): noise to add, already scaled by its std.
"""

# --- P: parameters ------------------------------------------------------
P_M, P_L, P_H, P_I, P_MGH, P_TARGET = 0, 1, 2, 3, 4, 5
P_KP, P_KD, P_KI, P_KPAS, P_DPAS, P_DSERVO, P_DERIV_A = 6, 7, 8, 9, 10, 11, 12
# estimate e (0 tilt, 1 gravity, 2 acceleration, 3 contact): base + e
P_EN, P_GAIN, P_THR, P_LPA, P_DEL = 13, 17, 21, 25, 29
# the visual space reference (eyes open): on, weight, dead zone, low-pass, delay
P_VEN, P_VW, P_VTHR, P_VLPA, P_VDEL = 33, 34, 35, 36, 37
P_MUSCLE = 38  # muscle activation low-pass coefficient (1: none)
NP = 39

# --- S: state -------------------------------------------------------------
S_INT, S_TILT_V, S_TILT_X, S_LP_G, S_LP_A, S_LP_C = 0, 1, 2, 3, 4, 5
S_W_PREV, S_ALPHA, S_H_PREV, S_TAU_A = 6, 7, 8, 9
S_VIS_X, S_VIS_V = 10, 11
# muscle activation state of the active torque parts: servo, tilt, gravity, accel, contact
S_MU = 12
NS = 17

# --- B: delay channels ------------------------------------------------------
CH_Y, CH_YD, CH_TX, CH_TV, CH_G, CH_A, CH_C, CH_VX, CH_VV = 0, 1, 2, 3, 4, 5, 6, 7, 8
NCH = 9

# --- W: scratch -------------------------------------------------------------
W_Q, W_QD, W_TAU, W_ASP, W_WSP, W_MUP, W_CX, W_CZ, W_CDX, W_CDZ = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
W_JUP, W_ASX, W_ASZ = 10, 11, 12
NW = 13

# --- R: recorded per step -------------------------------------------------
R_SERVO, R_PASSIVE, R_TILT, R_GRAVITY, R_ACCEL, R_CONTACT = 0, 1, 2, 3, 4, 5
R_EST_TILT, R_EST_GRAVITY, R_EST_ACCEL, R_EST_CONTACT = 6, 7, 8, 9
NR = 10
TORQUE_PARTS = ("servo", "passive", "tilt", "gravity", "acceleration", "contact")

# --- sensor vector ------------------------------------------------------------
SENS_QW, SENS_QX, SENS_QY, SENS_QZ, SENS_GYRO, SENS_AX, SENS_AZ = 0, 1, 2, 3, 4, 5, 6
NSENS0 = 7  # then q (N), qd (N), measured joint torque (N)

# --- noise vector -------------------------------------------------------------
NOISE_ANGLE, NOISE_GYRO, NOISE_AX, NOISE_AZ = 0, 1, 2, 3
NNOISE0 = 4  # then q (N), qd (N), torque (N)

# --- status codes returned by the step --------------------------------------
STATUS_OK, STATUS_FELL, STATUS_UNSTABLE = 0, 1, 2
