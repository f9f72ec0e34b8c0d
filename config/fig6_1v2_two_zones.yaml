# Hardware experiment of the paper's Fig. 6: one dog defends two zones from two sheep; the goal is inside the left zone.
name: fig6_1v2_two_zones
k_s: 0.3
k_g: 1.0
k_d: 0.08
r_s: 0.15
goal: [-0.6, 0.05]
zones: [[-0.6, 0.05, 0.3], [0.9, 0.1, 0.3]]
pens: []
sheep: [[2.1, 0.85], [2.3, 0.7]]
dogs: [[0.2, -0.7]]
duration: 30.0
control_rate: 50.0
substeps: 10
p1: auto
p2: auto
gamma: 5.0
collision: true
dog_max_speed: 1.0
controller: practical
offset_distance: 0.06
