"""The local map's storage: the packed parameters and counters every kernel shares, and the
voxel hash that holds the cells (numba, no ROS).

A cell is a cube of ``voxel_m``; its key packs its integer coordinates (ix, iy, iz), each
offset by ``KEY_OFF`` into ``KEY_BITS`` bits, so ``key >> KEY_BITS`` is its column (ix, iy) and
``key & KEY_MASK`` its iz. The table is open addressing over a power-of-two number of slots
(:func:`table_size`, at least twice the capacity, so a probe always ends), each slot ``EMPTY``
or the index of a cell in the cell arrays; :func:`find_cell` and :func:`insert_cell` probe
linearly from :func:`home_slot`.

Every kernel of the map compiles with ``error_model='numpy'`` (no zero-division check): every
divisor in them is a positive voxel, range, step, count or determinant, or is guarded, so no
result depends on it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# Packed map parameters (MP_*; MapParams.as_array).
MP_VOXEL = 0
MP_RADIUS = 1
MP_DECAY = 2
MP_HIT_MAX = 3
MP_GROUND_BAND = 4
MP_CLEAR_MARGIN = 5
MP_CLEAR_NO_RETURN = 6
MP_BLIND_SPEED = 7
MP_TRACK = 8
MP_TRACK_MAX = 9
MP_TRACK_MIN = 10
MP_TRACK_GAIN = 11
MP_TRACK_SCANS = 12
MP_TRACK_POINTS = 13
MP_TRACK_STRIDE = 14
MP_SIZE = 15

# Counters of the map (meta, int64).
MT_COUNT = 0      # cells stored
MT_CLUSTERS = 1   # clusters of the last integration
MT_DROPPED = 2    # returns refused since the start (capacity full)
MT_HARD = 3       # rows of the hard set
MT_CLEARED = 4    # cells freed by clearing, last integration
MT_SIZE = 5

KEY_OFF = 1 << 20
KEY_BITS = 21
KEY_MASK = (1 << KEY_BITS) - 1
EMPTY = -1


@numba.njit(cache=True, error_model='numpy')
def table_size(capacity):
    """Slots of the hash table for ``capacity`` cells: a power of two, at least twice it."""
    size = 1
    while size < 2 * capacity:
        size *= 2
    return size


@numba.njit(cache=True, error_model='numpy')
def cell_key(x, y, z, voxel):
    """The int64 key of the cell holding (x, y, z)."""
    ix = int(math.floor(x / voxel)) + KEY_OFF
    iy = int(math.floor(y / voxel)) + KEY_OFF
    iz = int(math.floor(z / voxel)) + KEY_OFF
    return (ix << (2 * KEY_BITS)) | (iy << KEY_BITS) | iz


@numba.njit(cache=True, error_model='numpy')
def home_slot(key, mask):
    """Home slot of ``key``: a murmur3-style finaliser, so that every bit of the packed
    (ix, iy, iz) reaches the low bits the mask keeps."""
    h = key ^ (key >> 33)
    h = h * np.int64(-49064778989728563)
    h = h ^ (h >> 29)
    h = h * np.int64(-4265267296055464877)
    h = h ^ (h >> 32)
    return h & mask


@numba.njit(cache=True, error_model='numpy')
def find_cell(table, keys, key):
    """The index of the cell of ``key`` (-1: not stored)."""
    mask = table.shape[0] - 1
    s = home_slot(key, mask)
    while True:
        idx = table[s]
        if idx == EMPTY:
            return -1
        if keys[idx] == key:
            return idx
        s = (s + 1) & mask


@numba.njit(cache=True, error_model='numpy')
def insert_cell(table, keys, key, idx):
    """Put cell ``idx`` (of ``key``, not yet in the table) into the first free slot from its
    home slot."""
    mask = table.shape[0] - 1
    s = home_slot(key, mask)
    while table[s] != EMPTY:
        s = (s + 1) & mask
    table[s] = idx
