robot:
  legs: 4
  hip: hinge
  body_length: 1.0
  body_width: 0.6
  body_height: 0.1
  body_mass: 4.0
  leg_length: 0.45
  leg_radius: 0.04
  leg_mass: 0.25
  tilt_deg: 22.5
  pitch_range_deg: 30.0
  roll_range_deg: 45.0
  servo_kv: 8.0
  torque_limit: 12.0
  max_speed: 6.283185307179586
  hand_kp: 10.0
  joint_damping: 0.05
  armature: 0.01
  friction: 1.0
  foot: capsule
terrain:
  kind: flat
  bump_first: 10.0
  bump_spacing: 5.0
  bump_count: 5
  bump_height: 0.1
  bump_width: 0.2
  contacts_per_leg: 2
sim:
  backend: mujoco
  dt: 0.01
  episode_s: 60
  solver: newton
  iterations: 4
  ls_iterations: 4
  linesearch: exact
  linsolve: auto
  broadphase: walls
  integrator: implicitfast
  cone: pyramidal
  fitness: final
  diverge_speed: 100.0
  diverge_height: 10.0
  unroll: 1
  threads: 0
  deterministic: 'off'
controller:
  kind: modular
  hidden_per_output: 2
  hand_period: 1.5
  hand_pattern: trot
  input_scale: raw
  paired: false
evolution:
  population: 200
  generations: 30
  tournament: 2
  sigma: 0.2
  mutation_prob: 0.5
  init_weight: 2.0
  elitism: 1
  strategy: paper
  lr: 0.01
run:
  seeds:
  - 0
  generations_per_call: 5
  progress: false
  tensorboard: false
  log_every: 1
  checkpoint_every: 10
  keep_checkpoints: 3
  resume: false
  devices: one
  shard: seeds
  eval_chunks: 0
  distributed: auto
  coordinator: ''
  num_processes: 0
  process_id: -1
experiment: flat
seeds:
- 6
- 7
- 8
- 9
generations: null
population: null
resume: false
cell_system:
  name: quadruped
  cells:
  - LF
  - RF
  - LR
  - RR
  arrows:
    lateral:
    - RF
    - LF
    - RR
    - LR
    longitudinal:
    - LR
    - RR
    - LF
    - RF
    diagonal:
    - RR
    - LR
    - RF
    - LF
  legs:
  - LF
  - RF
  - LR
  - RR
  patterns:
    pronk:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    pace:
    - 0.0
    - 0.5
    - 0.0
    - 0.5
    bound:
    - 0.0
    - 0.0
    - 0.5
    - 0.5
    trot:
    - 0.0
    - 0.5
    - 0.5
    - 0.0
    walk:
    - 0.0
    - 0.5
    - 0.75
    - 0.25
