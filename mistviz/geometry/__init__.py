"""Geometry of the particle-system picture, built from one 2D snapshot.

``outline``  the water bodies as polygons with holes (marching squares of a
             particle-coverage field);
``slab``     each body extruded into a closed pseudo-3D slab mesh;
``beads``    sphere centres on surface particles, in rows across the slab;
``mist``     the sub-particle-scale mist clouds of isolated particles and
             their density grid.

Nothing here imports OpenGL or ``pyvista.plotting``.
"""
