"""The MidBench environments: simulator, buildings, tasks and the frozen splits.

Modules: :mod:`.textures` (procedural texture bank), :mod:`.buildings` (frozen spec format),
:mod:`.generator` (procedural buildings), :mod:`.meshes` (trimesh meshes, mesh-file loader),
:mod:`.navgrid` (navigable floor), :mod:`.simulator` (pybullet world), :mod:`.episodes`,
:mod:`.splits` (manifest and checksums), :mod:`.freeze` (writes the frozen data), :mod:`.base`
and the tasks :mod:`.nav`, :mod:`.explore`, :mod:`.plan`, and :mod:`.topdown` (render pictures).
"""
