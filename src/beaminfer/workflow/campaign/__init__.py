"""A whole focal plane: every detector's beam from all its transits, T_b per channel.

``detector`` makes each detector's scenario, ``compute`` simulates, fits and samples one
detector, ``engine`` is the one NUTS call (batched when a batched sampler is there),
``run`` schedules the detectors on Dask, ``output`` writes the table and the channels'
T_b budgets, ``synthetic`` makes synthetic focal planes. See docs/campaign.md.
"""
