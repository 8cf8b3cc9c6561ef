"""Analysis of evolved behaviour: gaits read from leg joint angles (`mjxevo.analysis.gait`).

Ground floor: nothing here imports from the rest of mjxevo.
"""
