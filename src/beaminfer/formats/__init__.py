"""On-disk formats passed between stages: TOD, posterior, JSON products, provenance.

No physics here; every reader in the package goes through this layer.
"""
