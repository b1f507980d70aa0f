"""CMB skies convolved with asymmetric beams along scan circles (paper Sect. 3.3)."""
