"""Forward studies of the beam on the sky: CMB convolution (Sect. 3.3), straylight (Sect. 4)."""
