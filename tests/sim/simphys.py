"""ctypes binding of the simulator's pure-C physics (``firmware/sim/build/libsimphys.so``).

The structs mirror ``firmware/sim/src/plant.h``, ``drive.h`` and ``wip.h``
field by field (all doubles and ints, in order); ``lib()`` compares their
sizes with the C side's (``wip_sizeof``) so a drifted mirror fails loudly.
"""

from __future__ import annotations

import ctypes
import math
from functools import cache

from groundstation.sim import ensure_harness
from groundstation.sim._harness import SIM_DIR

LIB_PATH = SIM_DIR / "build" / "libsimphys.so"

DRIVE_COAST, DRIVE_ON, DRIVE_BRAKE = 0, 1, 2


class PlantParams(ctypes.Structure):
    _fields_ = [
        ("M_kg", ctypes.c_double),
        ("m_kg", ctypes.c_double),
        ("l_m", ctypes.c_double),
        ("I_kgm2", ctypes.c_double),
        ("g_mps2", ctypes.c_double),
        ("b_nspm", ctypes.c_double),
        ("fall_limit_rad", ctypes.c_double),
    ]


class PlantState(ctypes.Structure):
    _fields_ = [
        ("phi_rad", ctypes.c_double),
        ("phi_dot_rps", ctypes.c_double),
        ("x_m", ctypes.c_double),
        ("x_dot_mps", ctypes.c_double),
    ]


class DriveParams(ctypes.Structure):
    _fields_ = [
        ("r_a_ohm", ctypes.c_double),
        ("k_t_nm_per_a", ctypes.c_double),
        ("gear_ratio", ctypes.c_double),
        ("gear_eff", ctypes.c_double),
        ("coulomb_nm", ctypes.c_double),
        ("viscous_nms", ctypes.c_double),
        ("drop_v", ctypes.c_double),
        ("drop_v_per_a", ctypes.c_double),
        ("batt_v", ctypes.c_double),
        ("batt_r_ohm", ctypes.c_double),
    ]


class DriveIn(ctypes.Structure):
    _fields_ = [
        ("mode", ctypes.c_int * 2),
        ("duty", ctypes.c_double * 2),
    ]


class DriveOut(ctypes.Structure):
    _fields_ = [
        ("i_a", ctypes.c_double * 2),
        ("v_motor_v", ctypes.c_double * 2),
        ("v_term_v", ctypes.c_double),
        ("i_batt_a", ctypes.c_double),
        ("tau_wheel_nm", ctypes.c_double * 2),
    ]


class WipParams(ctypes.Structure):
    _fields_ = [
        ("body", PlantParams),
        ("r_m", ctypes.c_double),
        ("j_w_kgm2", ctypes.c_double),
        ("j_r_kgm2", ctypes.c_double),
        ("drive", DriveParams),
    ]


class Wip(ctypes.Structure):
    _fields_ = [
        ("p", WipParams),
        ("s", PlantState),
        ("lift_rad", ctypes.c_double),
        ("lift_rps", ctypes.c_double),
        ("fallen", ctypes.c_int),
        ("lifted", ctypes.c_int),
        ("stuck", ctypes.c_int),
        ("slip_dir", ctypes.c_int),
        ("region", ctypes.c_int * 2),
        ("in_", DriveIn),
        ("x_ddot_mps2", ctypes.c_double),
        ("phi_ddot_rps2", ctypes.c_double),
        ("out", DriveOut),
        ("tau_nm", ctypes.c_double),
    ]


class Plant(ctypes.Structure):
    _fields_ = [
        ("p", PlantParams),
        ("s", PlantState),
        ("x_ddot_mps2", ctypes.c_double),
        ("phi_ddot_rps2", ctypes.c_double),
        ("fallen", ctypes.c_int),
    ]


@cache
def lib() -> ctypes.CDLL:
    """The library, built with the harness (``make -C firmware/sim``) when stale."""
    ensure_harness()
    so = ctypes.CDLL(str(LIB_PATH))
    so.plant_default_params.restype = PlantParams
    so.drive_default_params.restype = DriveParams
    so.wip_default_params.restype = WipParams
    so.drive_coulomb_at_wheel_nm.restype = ctypes.c_double
    so.wip_energy.restype = ctypes.c_double
    so.wip_momentum.restype = ctypes.c_double
    so.wip_wheel_rel_rad.restype = ctypes.c_double
    so.wip_wheel_rel_rps.restype = ctypes.c_double
    so.wip_step.argtypes = [ctypes.POINTER(Wip), ctypes.c_double]
    so.plant_step.argtypes = [ctypes.POINTER(Plant), ctypes.c_double, ctypes.c_double]
    so.plant_init.argtypes = [
        ctypes.POINTER(Plant),
        ctypes.POINTER(PlantParams),
        ctypes.POINTER(PlantState),
    ]
    so.wip_accel.argtypes = [
        ctypes.POINTER(WipParams),
        ctypes.POINTER(PlantState),
        ctypes.c_double,
        ctypes.POINTER(ctypes.c_double),
        ctypes.POINTER(ctypes.c_double),
    ]
    so.drive_solve.argtypes = [
        ctypes.POINTER(DriveParams),
        ctypes.POINTER(DriveIn),
        ctypes.c_double,
        ctypes.c_int * 2,
        ctypes.POINTER(DriveOut),
    ]
    so.wip_sizeof.restype = ctypes.c_size_t
    so.wip_sizeof.argtypes = [ctypes.c_int]
    mirrors = (PlantParams, DriveParams, WipParams, DriveOut, Wip, Plant)
    for which, mirror in enumerate(mirrors):
        if so.wip_sizeof(which) != ctypes.sizeof(mirror):
            raise RuntimeError(f"{mirror.__name__} does not mirror the C struct (size differs)")
    so.plant_accel.argtypes = [
        ctypes.POINTER(PlantParams),
        ctypes.POINTER(PlantState),
        ctypes.c_double,
        ctypes.POINTER(ctypes.c_double),
        ctypes.POINTER(ctypes.c_double),
    ]
    return so


def state(
    phi_rad: float = 0.0, phi_dot_rps: float = 0.0, x_m: float = 0.0, x_dot_mps: float = 0.0
) -> PlantState:
    return PlantState(phi_rad, phi_dot_rps, x_m, x_dot_mps)


def wip_accel(p: WipParams, s: PlantState, tau_nm: float) -> tuple[float, float]:
    """(x'', phi'') of the wheeled robot on the floor under total wheel torque tau_nm."""
    xdd, pdd = ctypes.c_double(), ctypes.c_double()
    lib().wip_accel(ctypes.byref(p), ctypes.byref(s), tau_nm, ctypes.byref(xdd), ctypes.byref(pdd))
    return xdd.value, pdd.value


def drive_solve(
    p: DriveParams, modes: tuple[int, int], duties: tuple[float, float], w_rel_rps: float
) -> DriveOut:
    """Currents, terminal voltage and wheel torques of the drive at wheel speed w_rel_rps."""
    inp = DriveIn((ctypes.c_int * 2)(*modes), (ctypes.c_double * 2)(*duties))
    out = DriveOut()
    region = (ctypes.c_int * 2)(0, 0)
    lib().drive_solve(ctypes.byref(p), ctypes.byref(inp), w_rel_rps, region, ctypes.byref(out))
    return out


def new_wip(p: WipParams, s: PlantState) -> Wip:
    w = Wip()
    lib().wip_init(ctypes.byref(w), ctypes.byref(p), ctypes.byref(s))
    return w


def set_inputs(w: Wip, modes: tuple[int, int], duties: tuple[float, float]) -> None:
    w.in_.mode[0], w.in_.mode[1] = modes
    w.in_.duty[0], w.in_.duty[1] = duties
    lib().wip_update(ctypes.byref(w))


def step(w: Wip, dt_s: float, n: int = 1) -> None:
    for _ in range(n):
        lib().wip_step(ctypes.byref(w), dt_s)


def lift(w: Wip, lifted: bool) -> None:
    lib().wip_set_lifted(ctypes.byref(w), int(lifted))


def wheel_rel_rps(w: Wip) -> float:
    return float(lib().wip_wheel_rel_rps(ctypes.byref(w)))


def energy(p: WipParams, s: PlantState) -> float:
    return float(lib().wip_energy(ctypes.byref(p), ctypes.byref(s)))


def momentum(p: WipParams, s: PlantState) -> float:
    return float(lib().wip_momentum(ctypes.byref(p), ctypes.byref(s)))


DEG = math.pi / 180.0
