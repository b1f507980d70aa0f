"""Straylight from the Sun, Earth and Moon through the far sidelobes (paper Sect. 4)."""
