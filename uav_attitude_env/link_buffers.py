"""The packed buffers of the communication stage (docs/communication.md §1).

:class:`~uav_attitude_env.transmission.LinkStage` keeps every buffer of the stage, for B
envs, as a view into one float64 and one int64 array: :data:`F_FIELDS` and
:data:`I_FIELDS` name the fields in the order they lie there, :func:`stage_shapes` gives
their shapes, and the int64 array starts with :data:`HEADER` (sizes and flags) and one
offset per field. The fused step (:mod:`uav_attitude_env.pipeline`) takes just the two
arrays and cuts them into per-block views with :func:`stage_rows`.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["LEADER_PACKET", "STATE_PACKET", "F_FIELDS", "I_FIELDS", "HEADER", "stage_shapes",
           "alloc_stage", "stage_rows"]

#: leader packet: Q_d (4), ω_d (3, leader frame), ω̇_d (3)
LEADER_PACKET = 10
#: own-state packet part of a follower: Q̂ (4), ω̂ (3); the message follows
STATE_PACKET = 7

#: the stage's float64 fields, in the order they lie in its float64 buffer: sensor ring
#: (HQ, HW), packet rings (RF, RL), held packets (HF, HL), links in force (AF, BF),
#: measured state (Qm, Wm), per-link loss, G→B and B→G probabilities (P, PGB, PBG)
F_FIELDS = ("HQ", "HW", "RF", "RL", "HF", "HL", "AF", "BF", "Qm", "Wm", "P", "PGB", "PBG")
#: the int64 fields, after the header of the int64 buffer: sent step held (S), the
#: Gilbert–Elliott states (GB), the loss keys (key, read as uint64), the in-neighbour
#: slots (slot_src), per-link delays in steps (D)
I_FIELDS = ("S", "GB", "key", "slot_src", "D")
#: the header of the int64 buffer: sizes and flags, then one offset per field
HEADER = ("B", "N", "H", "PK", "K", "ds", "ge", "pinned")
_NH = len(HEADER)
(_HQ, _HW, _RF, _RL, _HF, _HL, _AF, _BF, _QM, _WM, _P, _PGB, _PBG, _S, _GB, _KEY, _SLOT,
 _D) = range(_NH, _NH + len(F_FIELDS) + len(I_FIELDS))


def stage_shapes(B: int, N: int, H: int, M: int, K: int, ds: int) -> dict[str, tuple]:
    """Shape of every field of the stage (:data:`F_FIELDS`, :data:`I_FIELDS`): ``H``
    packets per ring, ``M`` message floats, ``K`` in-link slots, ``ds`` steps of sensor
    delay. Fields with a leading ``B`` are per env (cut into blocks of rows). The rings
    (HQ, HW, RF, RL) are slot-major, ``(slots, B, ...)``: one step's entries of a block
    of envs lie together, so a step writes one contiguous run and reads another (the
    per-env layout cost the fused step about 6 % at B = 1024, docs/speed.md)."""
    PK = STATE_PACKET + M
    L = (N, N + 1)
    return {"HQ": (ds + 1, B, N, 4), "HW": (ds + 1, B, N, 3), "RF": (H, B, N, PK),
            "RL": (H, B, LEADER_PACKET), "HF": (B, N, N, PK), "HL": (B, N, LEADER_PACKET),
            "AF": (B, N, N), "BF": (B, N), "Qm": (B, N, 4), "Wm": (B, N, 3), "P": L,
            "PGB": L, "PBG": L, "S": (B, N, N + 1), "GB": (B, N, N + 1), "key": (B,),
            "slot_src": (B, N, K), "D": L}


def alloc_stage(B: int, N: int, H: int, M: int, K: int, ds: int, ge: bool, pinned: bool
                ) -> tuple[NDArray[np.float64], NDArray[np.int64], dict[str, NDArray]]:
    """Zeroed ``fbuf`` (float64), ``ibuf`` (int64, header first) and the named views."""
    shapes = stage_shapes(B, N, H, M, K, ds)
    size = {f: int(np.prod(sh)) for f, sh in shapes.items()}
    foff = np.cumsum([0] + [size[f] for f in F_FIELDS])
    ioff = _NH + len(F_FIELDS) + len(I_FIELDS) + np.cumsum([0] + [size[f] for f in I_FIELDS])
    fbuf, ibuf = np.zeros(foff[-1]), np.zeros(ioff[-1], dtype=np.int64)
    ibuf[:_NH] = (B, N, H, STATE_PACKET + M, K, ds, int(ge), int(pinned))
    ibuf[_NH:ioff[0]] = offsets = np.concatenate([foff[:-1], ioff[:-1]])
    views = {f: (fbuf if f in F_FIELDS else ibuf)[o:o + size[f]].reshape(shapes[f])
             for f, o in zip(F_FIELDS + I_FIELDS, offsets)}
    views["key"] = views["key"].view(np.uint64)
    return fbuf, ibuf, views


@njit(inline="always", cache=True)
def _rows(buf, ib, f, lo, hi, size):
    """Rows ``lo:hi`` of field ``f`` (``size`` elements per row), flat."""
    o = ib[f]
    return buf[o + lo * size:o + hi * size]


@njit(inline="always", cache=True)
def _slots(buf, ib, f, lo, hi, shape):
    """Envs ``lo:hi`` (axis 1) of the slot-major ring ``f`` of full ``shape``."""
    o = ib[f]
    n = 1
    for s in shape:
        n *= s
    return buf[o:o + n].reshape(shape)[:, lo:hi]


@njit(inline="always", cache=True)
def stage_rows(fb, ib, lo, hi):
    """The stage buffers of envs ``lo:hi`` out of the packed ``fb``, ``ib``
    (:func:`alloc_stage`, the same views as
    :class:`~uav_attitude_env.transmission.LinkStage` holds), grouped as
    :func:`~uav_attitude_env.transmission.transmit_rows` and
    :func:`~uav_attitude_env.transmission.observe32_rows` take them: ``(hist, ds, rings,
    held, buf, lk, key, graph, pinned, slot_src, active, first, Qm, Wm)``, every env
    active and none at a reset (the fused step's)."""
    N, H, PK, K, ds = ib[1], ib[2], ib[3], ib[4], ib[5]
    n = hi - lo
    L = N * (N + 1)
    flags = np.zeros(2 * n, np.bool_)  # every env active, none at a reset
    flags[:n] = True
    B, S = ib[0], ds + 1
    hist = (_slots(fb, ib, _HQ, lo, hi, (S, B, N, 4)), _slots(fb, ib, _HW, lo, hi, (S, B, N, 3)))
    rings = (_slots(fb, ib, _RF, lo, hi, (H, B, N, PK)),
             _slots(fb, ib, _RL, lo, hi, (H, B, LEADER_PACKET)))
    held = (_rows(fb, ib, _HF, lo, hi, N * N * PK).reshape((n, N, N, PK)),
            _rows(fb, ib, _HL, lo, hi, N * LEADER_PACKET).reshape((n, N, LEADER_PACKET)))
    buf = (_rows(ib, ib, _S, lo, hi, L).reshape((n, N, N + 1)),
           _rows(ib, ib, _GB, lo, hi, L).reshape((n, N, N + 1)))
    lk = (ib[ib[_D]:ib[_D] + L].reshape((N, N + 1)),
          fb[ib[_P]:ib[_P] + L].reshape((N, N + 1)),
          fb[ib[_PGB]:ib[_PGB] + L].reshape((N, N + 1)),
          fb[ib[_PBG]:ib[_PBG] + L].reshape((N, N + 1)), ib[6] != 0)
    graph = (_rows(fb, ib, _AF, lo, hi, N * N).reshape((n, N, N)),
             _rows(fb, ib, _BF, lo, hi, N).reshape((n, N)))
    return (hist, ds, rings, held, buf, lk, _rows(ib, ib, _KEY, lo, hi, 1).view(np.uint64),
            graph, ib[7] != 0, _rows(ib, ib, _SLOT, lo, hi, N * K).reshape((n, N, K)),
            flags[:n], flags[n:],
            _rows(fb, ib, _QM, lo, hi, N * 4).reshape((n, N, 4)),
            _rows(fb, ib, _WM, lo, hi, N * 3).reshape((n, N, 3)))
