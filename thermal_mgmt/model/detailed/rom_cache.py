"""The reduced model on disk: `reduced_model`, built once per content (rom_basis.build).

The key hashes the assembled system's arrays, the source of the modules the basis follows from
and the parameters it depends on, so an edit of any of them makes a new entry (no version number
to bump by hand); a damaged entry is rebuilt.
"""
import hashlib
import pathlib

import numpy as np

from thermal_mgmt.model.detailed.assemble import GAS
from thermal_mgmt.model.detailed.rom import ReducedModel
from thermal_mgmt.model.detailed.rom_basis import build
from thermal_mgmt.model.disk import cache_dir, write_npz


def _cache_path(key):
    return cache_dir() / f'rom-{key}.npz'


def _basis_modules():
    """The source files of the modules the basis follows from.

    The model, its basis (the sampling, the projection) and its kernels, and the boundary
    conditions' (the basis is built from their responses).
    """
    here = pathlib.Path(__file__).resolve().parent    # by path: rom imports no plant module
    return tuple(here / name for name in ('rom.py', 'rom_basis.py', 'rom_kernels.py', 'water.py',
                                         'passages.py', 'plant.py')) + (
        here.parent / 'combustion.py',)


def _system_digest(system):
    """A hash of the assembled system's arrays and of the basis modules' source.

    The key is the content: the arrays follow the geometry and assembly code, the source the
    sampling and the boundary conditions, so an edit of either makes a new entry (no version
    number to bump by hand).
    """
    digest = hashlib.sha256()
    for path in _basis_modules():
        digest.update(path.read_bytes())
    for array in (
        system.capacity_j_k,
        system.conduction.indptr,
        system.conduction.indices,
        system.conduction.data,
        system.group_kind,
        system.group_source,
        system.group_scale,
        system.group_resistance,
        system.group_region,
        system.group_passage,
        system.group_area.indptr,
        system.group_area.indices,
        system.group_area.data,
        system.positions.indptr,
        system.positions.indices,
        system.positions.data,
    ):
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


def reduced_model(system, boundary, params, config, cache=True):
    """The ReducedModel of a plant, from the on-disk cache when the inputs match."""
    text = repr(
        (
            _system_digest(system),
            params.geometry,
            params.mesh,
            params.materials,
            params.gas,
            params.water,
            params.mass,
            params.solver['rom_tolerance'],
            config.engine,
            config.combustion,
            GAS,
        )
    )
    key = hashlib.sha256(text.encode()).hexdigest()[:20]
    path = _cache_path(key)
    if cache and path.is_file():
        try:
            with np.load(path) as data:
                return ReducedModel(
                    *(
                        data[name]
                        for name in (
                            'basis',
                            'k_r',
                            'mats',
                            'matrix_group',
                            'vecs',
                            'positions_r',
                            'energy_r',
                        )
                    )
                )
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache entry is rebuilt below
    model = build(system, boundary, params.solver['rom_tolerance'])
    if cache:
        write_npz(path, basis=model.basis, k_r=model._base, mats=model._mats,
                  matrix_group=model._matrix_group, vecs=model._vecs,
                  positions_r=model._positions, energy_r=model._energy)
    return model
