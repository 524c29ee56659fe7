"""The physics core: meshes, rest geometry, materials, the static ``Model`` built by a
``ModelBuilder``, the ``State``, the shared kernels, diagnostics, fields and stability."""
