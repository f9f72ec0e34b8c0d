# Default arena scenario (herding_sim's embedded default; config/arena.yaml is the same file).
# The lab arena of the paper's group: x in [-1.44, 2.43] m, y in [-0.95, 1.08] m (14 ft x 7 ft).
# Two dog robots keep three sheep out of one protected zone whose centre is the sheep's goal.
name: arena
k_s: 0.3
k_g: 1.0
k_d: 0.08
r_s: 0.15
goal: [0.5, 0.05]
zones: [[0.5, 0.05, 0.3]]        # [x, y, radius] keep-out discs
pens: []                          # [x, y, radius] keep-in discs (Fig. 1b)
sheep: [[2.0, 0.6], [2.2, 0.35], [1.95, 0.3]]
dogs: [[-0.9, 0.7], [-0.9, -0.6]]
duration: 20.0
control_rate: 50.0
substeps: 10
p1: auto
p2: auto
gamma: 5.0
collision: true
dog_max_speed: 1.0              # m/s, Khepera IV wheel top speed
controller: practical             # paper | practical | parked (docs/vocabulary.md)
offset_distance: 0.06
