# §2.2, eq. (1), Figure 2: four identical cells; arrow type k names, for each cell, the cell
# whose state is argument k+2 of F (argument 1 is the cell itself).
#   ẋ1 = F(x1, x2, x3, x4)   ẋ2 = F(x2, x1, x4, x3)   ẋ3 = F(x3, x4, x1, x2)   ẋ4 = F(x4, x3, x2, x1)
# Cells 1..4 are assigned to legs LF, RF, LR, RR, so ρ = (1 2)(3 4) swaps left and right and
# τ = (1 3)(2 4) swaps front and rear.
name: quadruped
cells: [LF, RF, LR, RR]
arrows:
  lateral: [RF, LF, RR, LR]
  longitudinal: [LR, RR, LF, RF]
  diagonal: [RR, LR, RF, LF]
legs: [LF, RF, LR, RR]
# Table 1: the phase (fraction of a period; larger is ahead in time) of each cell in each gait;
# symmetry.table1 derives the first four from ρ (the 'lateral' map) and τ ('longitudinal').
# 'walk' is no pattern of this system (legs a quarter period apart need a symmetry of order
# 4): the four-beat walk, legs LR, RF, RR, LF in turn, kept to show that the bumps of §4.3
# can be crossed by an open-loop gait (experiment/bumps.yaml).
# These are the only statement of the patterns: CellSystemConfig's defaults and the gait
# analysis (mjxevo/analysis/gait.py) read them from here (config.stock_cell_system).
patterns:
  pronk: [0.0, 0.0, 0.0, 0.0]  # θ_ρ = 0,   θ_τ = 0
  pace: [0.0, 0.5, 0.0, 0.5]   # θ_ρ = T/2, θ_τ = 0: left legs together, right legs together
  bound: [0.0, 0.0, 0.5, 0.5]  # θ_ρ = 0,   θ_τ = T/2: front pair, then rear pair
  trot: [0.0, 0.5, 0.5, 0.0]   # θ_ρ = T/2, θ_τ = T/2: diagonals LF+RR, RF+LR
  walk: [0.0, 0.5, 0.75, 0.25]
