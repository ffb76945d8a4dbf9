"""The Blender data layer: a take as objects and keys, read and written in bulk.

``take_data`` builds a take from a ``core.Take`` and reads it back from the keys, ``keys`` moves whole
key arrays through ``foreach_get`` / ``foreach_set``, ``anim_compat`` hides the 4.2 / 4.4+ action API
difference, ``gap_list`` derives the panel's gap list from the keys, ``options`` holds the enum items
the settings and the operators share, and ``library`` locates the prior library cache. Nothing here
registers a class: ``operators`` and ``ui`` build on these modules.
"""
