# Hardware experiment of the paper's Fig. 4: one dog keeps one sheep out of a zone centred on its goal.
name: fig4_1v1
k_s: 0.3
k_g: 1.0
k_d: 0.08
r_s: 0.15
goal: [0.5, 0.05]
zones: [[0.5, 0.05, 0.3]]
pens: []
sheep: [[1.9, 0.6]]
dogs: [[-0.8, -0.5]]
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
