"""The ray client of a SimWorld: a pybullet client that is never stepped, holding the terrain as a
triangle mesh (split along the same diagonals as the physics heightfield) for the LiDAR's rays.

Building the mesh and its BVH costs about 0.35 s for a 256 x 256 terrain, and the closed-loop
evaluations build a fresh world on the same terrain many times per environment (a phase, then
each variant and goal). So a closed world hands its ray client back here, emptied of its robots'
proxies and boxes, and the next world on the same terrain takes it instead of building another
(one client is kept per process; a world on another terrain, or a second world open at the same
time, gets a new one). A ray's result depends only on the bodies present, which are the same, so
the scans are the same as with a fresh client; only the body ids of the proxies differ, and the
worlds use their own.
"""
from __future__ import annotations

import hashlib

import numpy as np

from ctramp_sim.pybullet_loader import pb
from ctramp_sim.terrain import Terrain

_spare: dict[tuple, tuple[int, int]] = {}   # terrain key -> (client, mesh body), at most one


def _key(terrain: Terrain) -> tuple:
    h = np.ascontiguousarray(terrain.heights)
    return (float(terrain.resolution_m), h.shape, str(h.dtype), hashlib.sha1(h.tobytes()).hexdigest())


def _build(terrain: Terrain) -> tuple[int, int]:
    client = pb.connect(pb.DIRECT)
    h = terrain.heights
    ny, nx = h.shape
    res = terrain.resolution_m
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny))  # (ny, nx) each
    vertices = np.stack([(ii + 0.5) * res, (jj + 0.5) * res, h], axis=-1).reshape(-1, 3)
    v = (jj[:-1, :-1] * nx + ii[:-1, :-1]).ravel()  # lower-left vertex of each quad
    # Split each quad along (i+1, j)-(i, j+1), as Bullet's heightfield does.
    tris = np.concatenate([np.stack([v, v + 1, v + nx], 1), np.stack([v + 1, v + nx + 1, v + nx], 1)])
    # lists, not arrays: pybullet reads a list several times faster than an array's items
    shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=vertices.tolist(),
                                    indices=tris.ravel().astype(int).tolist(),
                                    flags=pb.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=client)
    return client, pb.createMultiBody(0, shape, basePosition=[0, 0, 0], physicsClientId=client)


def acquire(terrain: Terrain) -> tuple[int, int, tuple]:
    """(client, mesh body, key) for a new world on ``terrain``: the spare one when it holds this
    terrain, else a new one."""
    key = _key(terrain)
    spare = _spare.pop(key, None)
    if spare is not None and pb.isConnected(spare[0]):
        return spare[0], spare[1], key
    return (*_build(terrain), key)


def release(client: int, mesh_body: int, key: tuple) -> None:
    """A closing world's client: every body but the mesh is removed and the client kept as the
    spare (the previous spare is disconnected)."""
    if not pb.isConnected(client):
        return
    bodies = [pb.getBodyUniqueId(i, physicsClientId=client) for i in range(pb.getNumBodies(physicsClientId=client))]
    for body in bodies:
        if body != mesh_body:
            pb.removeBody(body, physicsClientId=client)
    for old, _ in list(_spare.values()):
        if old != client and pb.isConnected(old):
            pb.disconnect(old)
    _spare.clear()
    _spare[key] = (client, mesh_body)


def discard_spare() -> None:
    """Disconnect the spare client (tests; a long-lived process that is done with its terrain)."""
    for client, _ in _spare.values():
        if pb.isConnected(client):
            pb.disconnect(client)
    _spare.clear()
