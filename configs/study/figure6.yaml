# @package study
# §4, Figure 6: flat, bumps, hexapod and universal hips, modular and non-modular controllers,
# 10 runs of 500 generations each (population 200, 60 s episodes), and the hand-designed
# baselines; every StudyConfig field is at its default (mjxevo/study.py).
name: figure6
