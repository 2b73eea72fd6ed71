"""Reading Quake II maps: PACK archives, IBSP v38 files, their entities and meshes.

``pak`` reads a PACK directory, ``bsp`` a BSP's header, lumps and entities,
``mesh`` fans the world's faces into triangles and ``find`` locates the maps
the demos name among loose files and paks. Format constants live in
``formats``; every reader raises :class:`MapError` naming the file and offset.
"""
