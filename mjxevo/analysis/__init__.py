"""Seeing and measuring evolved behaviour.

`gait` (pure numpy, imports nothing of mjxevo) labels gaits from joint angles; `plots`
reads only run folders; `record`, `render`, `viewer` and `report` sit on top of the
package (they simulate through `train` and `sim`), and `commands` holds their CLI verbs.
"""
