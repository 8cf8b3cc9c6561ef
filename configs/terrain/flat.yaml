# §4.2: flat ground (bump_* apply only to kind: bumps).
kind: flat
bump_first: 10.0
bump_spacing: 5.0
bump_count: 5
bump_height: 0.1
bump_width: 0.2
contacts_per_leg: 2
