# §4.3, Figure 7: five walls in concentric squares around the start, aligned with the axes,
# the first 10 m from the centre, then every 5 m (10, 15, 20, 25, 30); unit = 1 m.
#
# bump_height calibration (60 s episodes; "CPU" = CPU MuJoCo, "MJX" = MJX on CPU):
# - The hand-designed trot (period 1.5 s, 18 m on flat in 60 s) crosses walls of 0.03 m,
#   crosses the first wall or not at 0.035–0.04 m depending on where its legs meet it, and
#   from 0.045 m on always stalls at the first one, front legs over and rear legs against
#   it: with the first wall shifted to 9.8/9.9/10.0/10.1/10.2 m its fitness at 0.05 m is
#   10.1/10.2/10.3/10.4/10.5 (CPU); MJX 10.27. Its feet rise only ~7 cm at the front of the
#   cone they trace (§3.1), and a trot leaves two feet on the ground to lift the others.
# - A better gait crosses: the four-beat walk (cell_system pattern 'walk', legs a quarter
#   period apart, three feet always down) at period 1.25 s clears walls up to 0.07 m at
#   full speed: 24.9 m at 0.05 m against 25.0 m on flat (CPU), MJX 25.0 m, past three
#   walls (re-measured after the contact-frame fix, at ls_iterations 4: 23.0 m against
#   22.9 m on flat, CPU; MJX 22.7 m; still three walls). `mjxevo eval experiment=bumps controller=hand controller.hand_pattern=walk
#   controller.hand_period=1.25`. Pronk, pace and bound at periods 1.25–3 s cross no wall
#   of 0.04 m; of 512 open-loop patterns (phases in quarters, ±direction, 4 periods) 70
#   cross a 0.05 m wall placed 2 m away. An evolved modular controller (CPU GA, population 100, 40
#   generations, walls 2 m apart) crossed three 0.05 m walls in 30 s, sideways.
# So 0.05 m: 25 % above the trot's crossing threshold, well below the walk's.
kind: bumps
bump_height: 0.05
